"""Trim + linearisation + eigenmodes at one flight condition, and trim-file contents.

:func:`linear_model_for` is what the linear plant uses for CG and mass changes: it
re-trims and re-linearises JSBSim's F-16 with the changed dynamics (cached per process).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import jsbsim

from f16rl.aircraft.linearise import linearise
from f16rl.aircraft.modes import eigenmodes
from f16rl.aircraft.session import (
    ELEVATOR_LAG_RAD_S, ELEVATOR_LIMIT_DEG, ELEVATOR_RATE_LIMIT_DEG_S, ENGINE_LAG_S, Session,
)
from f16rl.aircraft.trim import TrimCondition, trim_session
from f16rl.model import trimfile
from f16rl.model.states import FT_TO_M
from f16rl.model.linear import LinearModel
from f16rl.model.trimfile import TrimPoint


@dataclass(frozen=True)
class OperatingPoint:
    condition: TrimCondition
    point: TrimPoint
    linear_model: LinearModel
    modes: list
    aircraft_digest: str


def _fmt(x: float) -> str:
    return f"{x:g}".replace("-", "m").replace(".", "p")


def trim_name(cond: TrimCondition) -> str:
    """f16_h<alt>ft_v<speed>fps[_cg<shift>in][_m<change>lb][_ee<factor>]: the default trim file name."""
    name = f"f16_h{_fmt(cond.altitude_ft)}ft_v{_fmt(cond.speed_fps)}fps"
    if cond.cg_shift_in:
        name += f"_cg{_fmt(cond.cg_shift_in)}in"
    if cond.mass_change_lb:
        name += f"_m{_fmt(cond.mass_change_lb)}lb"
    if cond.elevator_effectiveness != 1.0:
        name += f"_ee{_fmt(cond.elevator_effectiveness)}"
    return name


def operating_point(cond: TrimCondition, session: Session | None = None) -> OperatingPoint:
    """Trim, linearise and analyse at ``cond``; raises TrimError if it cannot be trimmed."""
    session = session or Session(dynamics=cond.dynamics)
    point = trim_session(session, cond)
    model = linearise(session, point)
    return OperatingPoint(cond, point, model, eigenmodes(model), session.aircraft.digest)


def trim_data(op: OperatingPoint, name: str) -> dict:
    """The trim file's contents (no timestamps: regenerating gives the same bytes)."""
    meta = {
        "elevator_actuator": {
            "lag_rad_s": ELEVATOR_LAG_RAD_S, "rate_limit_deg_s": ELEVATOR_RATE_LIMIT_DEG_S,
            "limit_deg": ELEVATOR_LIMIT_DEG,
        },
        "engine": {
            "lag_s": ENGINE_LAG_S,
            "thrust_map": "T = idle + gain * pos^2, pos = 2 * throttle_cmd_norm <= 1 (no afterburner)",
            "thrust_map_idle_lbf": op.point.thrust_map_idle_lbf,
            "thrust_map_gain_lbf": op.point.thrust_map_gain_lbf,
        },
        "flaps": "leading and trailing edge fixed at 0 (retracted)",
        "generated_by": "f16rl trim",
    }
    return trimfile.to_dict(name, op.point, op.linear_model, op.modes, jsbsim.__version__, op.aircraft_digest, meta)


@functools.lru_cache(maxsize=32)
def _cached(cond: TrimCondition) -> LinearModel:
    return operating_point(cond).linear_model


def linear_model_for(
    dynamics=None,
    trim_condition: TrimCondition | None = None,
    *,
    h_m: float | None = None,
    V_mps: float | None = None,
    cg_shift_in: float | None = None,
    mass_change_lb: float | None = None,
    elevator_effectiveness: float | None = None,
) -> LinearModel:
    """The 9-state model re-trimmed and re-linearised with changed dynamics (cached per process).

    ``dynamics`` is an ``f16rl.plants.base.Dynamics`` (or anything with its three fields);
    ``trim_condition`` gives altitude and speed (default 15000 ft, 500 ft/s; its own dynamics
    fields are replaced by ``dynamics``). The keywords override either: ``h_m``/``V_mps`` the
    trim altitude (m) and true airspeed (m/s), the others single dynamics fields.
    Raises TrimError if the changed aircraft cannot be trimmed there.
    """
    base = trim_condition or TrimCondition()
    alt_ft = base.altitude_ft if h_m is None else round(h_m / FT_TO_M, 6)
    speed_fps = base.speed_fps if V_mps is None else round(V_mps / FT_TO_M, 6)

    def pick(explicit, name):
        if explicit is not None:
            return float(explicit)
        return float(getattr(dynamics if dynamics is not None else base, name))

    cond = TrimCondition(
        altitude_ft=float(alt_ft), speed_fps=float(speed_fps),
        cg_shift_in=pick(cg_shift_in, "cg_shift_in"), mass_change_lb=pick(mass_change_lb, "mass_change_lb"),
        elevator_effectiveness=pick(elevator_effectiveness, "elevator_effectiveness"),
    )
    return _cached(cond)
