"""The controllers a graph can fly (parameter controller.type), each registered by one module of this package.

Every module of this package is imported the first time the registry is read (:func:`kinds`), and calls
:func:`register` with a :class:`ControllerKind`: its name (the value of controller.type, and the name of its
parameter section), a one-line summary, the :class:`~tiltrotor_ros.core.spec.Spec` of each key of its section,
and the function that builds it from the vehicle and the validated parameters. The parameter schema
(core/params.py) takes the sections and the choices of controller.type from here, and every command line,
campaign, study and benchmark takes its list of controllers from :func:`names`. So a new built-in controller
is one module here plus its section's values in params/controller.yaml.

A controller object (what ``build`` returns) has

- ``update(t, state, reference) -> JerkCommand`` (core/control.py State, Reference, JerkCommand): the wrench
  rate for the allocator and the 24-entry error vector (eq. 21; the node reports the norm of its first three
  entries, the position error); a non-finite input raises a TiltrotorError naming it;
- ``saturated() -> bool``: whether an integrator is at its anti-windup bound (the controller's status).

Controllers are what the paper compares; :data:`PAPER` names the two it flew, for the studies that reproduce
its comparison (the paper's figures are about those two, whatever else is registered).
"""

from __future__ import annotations

import importlib
import pkgutil
import re
from dataclasses import dataclass, field
from typing import Callable, Mapping

from tiltrotor_ros.core.spec import Spec

__all__ = ["ControllerKind", "PAPER", "register", "kinds", "names", "schema", "make_controller"]

#: the controllers of the OMAV paper (section 4.2-4.3), in the order its tables give them
PAPER = ("lqri", "pid")


@dataclass(frozen=True)
class ControllerKind:
    """One controller the graph can fly: ``name`` (controller.type and its parameter section), ``summary``,
    ``build(vehicle, params)`` (core/vehicle.py Vehicle, core/params.py Params) returning the controller, and
    ``params``: the Spec of each key of its section, named "<name>.<key>"."""

    name: str
    summary: str
    build: Callable
    params: Mapping[str, Spec] = field(default_factory=dict)


_KINDS: dict[str, ControllerKind] = {}
_loaded = False


def register(kind: ControllerKind) -> ControllerKind:
    """Add ``kind`` to the registry (a module of this package calls it once, when imported). ValueError for
    a name that is not a lower-case identifier or is taken, or a parameter outside the kind's section."""
    if not re.fullmatch(r"[a-z][a-z0-9_]*", kind.name):
        raise ValueError(f"controller name {kind.name!r}: a lower-case identifier (it is a parameter section)")
    if kind.name in _KINDS:
        raise ValueError(f"controller {kind.name!r} is registered twice")
    stray = [k for k in kind.params if not k.startswith(kind.name + ".")]
    if stray:
        raise ValueError(f"controller {kind.name!r}: parameters {', '.join(stray)} are outside its section "
                         f"{kind.name}.*")
    _KINDS[kind.name] = kind
    return kind


def kinds() -> dict[str, ControllerKind]:
    """Every registered controller by name: the paper's first (PAPER), then the others by name."""
    global _loaded
    if not _loaded:
        _loaded = True
        for mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
            importlib.import_module(f"{__name__}.{mod.name}")
    order = [n for n in PAPER if n in _KINDS] + sorted(n for n in _KINDS if n not in PAPER)
    return {n: _KINDS[n] for n in order}


def names() -> tuple[str, ...]:
    """The values controller.type may take."""
    return tuple(kinds())


def schema() -> dict[str, Spec]:
    """The parameter sections of every controller, for the schema (core/params.py)."""
    return {k: s for kind in kinds().values() for k, s in kind.params.items()}


def make_controller(vehicle, params):
    """The controller of ``params["controller.type"]`` for ``vehicle``."""
    return kinds()[params["controller.type"]].build(vehicle, params)
