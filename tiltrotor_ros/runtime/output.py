"""Writing results for people and scripts: JSON files that say where they went."""

from __future__ import annotations

import json
from pathlib import Path


def write_json(path: Path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` (parents created) and say so."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=2))
    print(f"wrote {path}")
