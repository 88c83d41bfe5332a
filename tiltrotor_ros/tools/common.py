"""Small helpers of the command-line tools."""

from __future__ import annotations

import argparse
from pathlib import Path

from tiltrotor_ros.runtime.output import write_json


def seconds_and_out(doc: str, seconds: float, what: str, argv=None, name="--seconds") -> argparse.Namespace:
    """The options every measurement tool has: how long to simulate and where to write the JSON."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(name, type=float, default=seconds, help=what)
    ap.add_argument("--out", type=Path, help="JSON file for the figures")
    return ap.parse_args(argv)


def finish(args, data) -> int:
    """Write ``data`` as JSON to ``args.out`` when given; returns 0, the tool's exit status."""
    if args.out:
        write_json(args.out, data)
    return 0
