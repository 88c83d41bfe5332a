"""What the FAST-Hex command lines share: the paper's figures, the model of a parameter file, output
directories, plotting and JSON-safe values."""

from __future__ import annotations

import math
from datetime import datetime
from pathlib import Path

import numpy as np

from tiltrotor_ros.studies.fasthex.model import FastHex, load_params

ROOT = Path(__file__).resolve().parents[3]
#: Paper figures (section IV) the measurements are compared with.
PAPER = {"energy_kJ": {(0.0, 0.0): 1.6933, (55.0, 15.0): 2.6404}, "sweep_min_kJ": 1.6495, "sweep_min_alpha_deg": 0.0,
         "sweep_J_per_deg": 70.5, "sweep_case4_kJ": 1.7191, "alpha_case4_deg": 3.4785,
         "alpha_case31_deg": -86.5215, "alpha_case4_cf17_deg": 3.0892, "hover_speed_rad_s": 395.483}


# ---------------------------------------------------------------------------------- helpers
def load_model(params_file, speed_unit=None, **overrides) -> FastHex:
    """The FAST-Hex model of a parameter file (None: the default), with --speed-unit applied if given."""
    if speed_unit:
        overrides.setdefault("coefficient_speed_unit", speed_unit)
    return FastHex(load_params(params_file, **overrides))


def model_of(args, **overrides) -> FastHex:
    """The FAST-Hex model of ``args.params`` (None: the default file), with ``args.speed_unit`` (if set) and
    ``overrides`` applied."""
    return load_model(args.params, getattr(args, "speed_unit", None), **overrides)


def out_dir(args, what: str) -> Path:
    """The output directory ``args.out`` (default bags/fasthex/<what>_<date-time>/), created if missing."""
    out = args.out or ROOT / "bags" / "fasthex" / f"{what}_{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def plt_agg():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finite_or_none(v):
    """``v``, or None when it is None or a non-finite float (NaN, Inf)."""
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v


def clean(obj):
    """JSON-safe copy: NaN/Inf -> None, numpy -> Python."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return finite_or_none(float(obj))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj
