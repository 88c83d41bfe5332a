"""Typed errors of tiltrotor_ros.

Every error says what was wrong and how to fix it. They subclass the built-in exception a caller
would expect (a wrong shape is a ValueError), so generic handlers still work.
"""

#: the plant's exit code when its lockstep ticks were answered too late (sim.lockstep_deadline, for
#: sim.lockstep_deadline_ticks ticks in a row: nodes/plant.py); the supervisor names the nodes that answer
EXIT_LATE = 5


class TiltrotorError(Exception):
    """Base class of all errors raised by tiltrotor_ros."""


class ParameterError(TiltrotorError, ValueError):
    """A parameter file or value is invalid (unknown key, wrong type, out of range, inconsistent).

    Attributes name the file, the key and the offending value when they are known.
    """

    def __init__(self, message, *, file=None, key=None, value=None, allowed=None):
        self.file = str(file) if file is not None else None
        self.key = key
        self.value = value
        self.allowed = allowed
        parts = []
        if self.file:
            parts.append(self.file)
        if key:
            parts.append(f"parameter '{key}'")
        prefix = ": ".join(parts)
        text = f"{prefix}: {message}" if prefix else message
        if value is not None:
            text += f" (got {value!r})"
        if allowed is not None:
            text += f"; allowed: {allowed}"
        super().__init__(text)


class ShapeError(TiltrotorError, ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(TiltrotorError, ValueError):
    """An argument contains NaN or Inf."""
