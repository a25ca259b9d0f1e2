"""Everything that touches JSBSim: the assembled F-16, its session, trim and linearisation.

Public names: ``assemble`` (derived aircraft in a cache dir), ``Session`` (silenced
FGFDMExec with settings re-applied after resets), ``TrimCondition``/``TrimPoint``/``trim``,
``linearise``, ``eigenmodes``, ``operating_point`` and ``linear_model_for`` (re-trim and
re-linearise with changed dynamics, cached). Imported lazily so that ``import f16rl.aircraft``
costs nothing until used.
"""

from __future__ import annotations

import importlib

_PUBLIC = {
    "assemble": "f16rl.aircraft.assemble",
    "Session": "f16rl.aircraft.session",
    "TrimCondition": "f16rl.aircraft.trim",
    "TrimPoint": "f16rl.model.trimfile",
    "trim": "f16rl.aircraft.trim",
    "linearise": "f16rl.aircraft.linearise",
    "eigenmodes": "f16rl.aircraft.modes",
    "operating_point": "f16rl.aircraft.operating",
    "linear_model_for": "f16rl.aircraft.operating",
}
__all__ = list(_PUBLIC)


def __getattr__(name: str):
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'f16rl.aircraft' has no attribute {name!r}")
