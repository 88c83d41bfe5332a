"""What a parameter may be (:class:`Spec`), without the schema or any file: the schema (core/params.py) and
the controllers that bring their own parameter sections (tiltrotor_ros/controllers/) both describe their
keys with it."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Spec", "real", "reals"]


@dataclass(frozen=True)
class Spec:
    """What one parameter may be.

    kind: ``float``, ``int``, ``bool`` or ``str`` (for arrays: the element type).
    size: ``None`` for a scalar, an int for an array of exactly that length.
    lo, hi: inclusive bounds (``lo_open``/``hi_open`` make them exclusive) for numbers and elements.
    choices: allowed values for strings or ints.
    """

    kind: type
    description: str
    unit: str = ""
    size: int | None = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple | None = None

    def allowed(self) -> str:
        """A human-readable statement of what this parameter accepts."""
        what = {float: "a double", int: "an integer", bool: "true or false", str: "a string"}[self.kind]
        if self.size is not None:
            what = f"a list of exactly {self.size} " + {
                float: "doubles", int: "integers", bool: "booleans", str: "strings"
            }[self.kind]
        rng = []
        if self.lo is not None:
            rng.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            rng.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        if rng:
            what += (" each" if self.size is not None else "") + " " + " and ".join(rng)
        if self.choices is not None:
            what += " one of " + ", ".join(repr(c) for c in self.choices)
        if self.unit:
            what += f" [{self.unit}]"
        return what


def real(description, unit="", **kw):
    """The Spec of a float scalar; ``kw`` sets the other fields of Spec (lo, hi, ...)."""
    return Spec(float, description, unit, **kw)


def reals(size, description, unit="", **kw):
    """The Spec of a float array of exactly ``size`` entries; ``kw`` sets the other fields of Spec (lo, hi, ...)."""
    return Spec(float, description, unit, size=size, **kw)
