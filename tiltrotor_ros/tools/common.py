"""Small helpers of the command-line tools."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def write_json(path: Path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` (parents created) and say so."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    print(f"wrote {path}")


def seconds_and_out(doc: str, seconds: float, what: str, argv=None, name="--seconds") -> argparse.Namespace:
    """The options every measurement tool has: how long to simulate and where to write the JSON."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(name, type=float, default=seconds, help=what)
    ap.add_argument("--out", type=Path, help="JSON file for the figures")
    return ap.parse_args(argv)


def finish(args, data) -> int:
    if args.out:
        write_json(args.out, data)
    return 0
