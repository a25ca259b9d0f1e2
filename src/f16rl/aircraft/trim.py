"""Straight-and-level trim of the assembled F-16, and the static thrust map at the trim.

The trim is JSBSim's own longitudinal trim (``simulation/do_simple_trim = 0``: alpha for
wdot, throttle for udot, pitch trim for qdot) started from a cold level IC. A failure is
an :class:`f16rl.errors.TrimError` whose one-line message names the condition.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from f16rl.aircraft import properties as P
from f16rl.aircraft.session import ELEVATOR_FULL_SCALE_DEG, MassSettings, Session
from f16rl.errors import TrimError
from f16rl.model.trimfile import TrimPoint

#: throttle-pos-norm half-step used to measure the static thrust map (-)
_MAP_STEP_NORM = 0.02
#: equilibrium tolerances after JSBSim reports success
_MAX_ACCEL_FPS2 = 0.01
_MAX_QDOT_RAD_S2 = 1e-4

__all__ = ["TrimCondition", "TrimPoint", "trim", "trim_session", "describe"]


@dataclass(frozen=True)
class TrimCondition:
    """What to trim for: straight and level flight at an altitude and a true airspeed."""

    altitude_ft: float = 15000.0
    speed_fps: float = 500.0
    cg_shift_in: float = 0.0  # positive aft
    mass_change_lb: float = 0.0
    elevator_effectiveness: float = 1.0

    @property
    def dynamics(self) -> MassSettings:
        return MassSettings(self.elevator_effectiveness, self.cg_shift_in, self.mass_change_lb)


def describe(cond: TrimCondition) -> str:
    text = f"h = {cond.altitude_ft:g} ft, V = {cond.speed_fps:g} ft/s"
    if cond.cg_shift_in:
        text += f", CG shift {cond.cg_shift_in:+g} in"
    if cond.mass_change_lb:
        text += f", mass change {cond.mass_change_lb:+g} lb"
    if cond.elevator_effectiveness != 1.0:
        text += f", elevator effectiveness {cond.elevator_effectiveness:g}"
    return text


def run_trim(session: Session, cond: TrimCondition) -> None:
    """Reset ``session`` to the cold IC of ``cond`` and trim it; raise TrimError on failure."""
    if not (math.isfinite(cond.altitude_ft) and math.isfinite(cond.speed_fps)) or cond.speed_fps <= 0:
        raise TrimError(f"cannot trim {describe(cond)}: altitude and speed must be finite, speed > 0")
    session.dynamics = cond.dynamics
    session.set_level_ic(cond.altitude_ft, cond.speed_fps)
    session.reset()
    fdm = session.fdm
    try:
        fdm[P.SIM_DO_SIMPLE_TRIM] = 0
    except RuntimeError as exc:  # jsbsim.TrimFailureError
        raise TrimError(
            f"cannot trim straight and level flight at {describe(cond)}: JSBSim's trim did not converge "
            f"({str(exc).strip().splitlines()[0] if str(exc).strip() else 'no equilibrium'})"
        ) from None
    if (
        abs(fdm[P.UDOT_FPS2]) > _MAX_ACCEL_FPS2
        or abs(fdm[P.WDOT_FPS2]) > _MAX_ACCEL_FPS2
        or abs(fdm[P.QDOT_RAD_SEC2]) > _MAX_QDOT_RAD_S2
    ):
        raise TrimError(f"cannot trim straight and level flight at {describe(cond)}: residual accelerations too large")
    if 2.0 * fdm[P.THROTTLE_CMD_NORM] > 1.0:
        raise TrimError(
            f"cannot trim straight and level flight at {describe(cond)}: needs afterburner "
            f"(throttle {fdm[P.THROTTLE_CMD_NORM]:.3f} > 0.5), outside the thrust map"
        )
    alpha = fdm[P.ALPHA_RAD]
    if not (-10.0 <= math.degrees(alpha) <= 45.0):
        raise TrimError(f"cannot trim straight and level flight at {describe(cond)}: alpha outside the aero tables")


def steady_thrust_lbf(session: Session, throttle_pos_norm: float) -> float:
    """Steady engine thrust at the current flight condition for a throttle position (lbf).

    Runs with integration suspended and in trim mode, so nothing but the engine moves.
    """
    fdm = session.fdm
    fdm[P.THROTTLE_CMD_NORM] = throttle_pos_norm / 2.0  # stock channel: pos = 2 x cmd
    fdm.run()
    fdm.get_propulsion().get_steady_state()
    fdm.run()
    return fdm[P.THRUST_LBS]


def _thrust_map(session: Session, pos0: float, thrust0_lbf: float) -> tuple[float, float]:
    """(idle_lbf, gain_lbf) of JSBSim's turbine law T = idle + gain * pos^2 at this condition.

    Below afterburner JSBSim's turbine thrust is idle + mil * N2norm^2 with N2norm = pos in
    the steady state, so two measured points give the law exactly; it is anchored at the
    trim so that the map returns the trim throttle for the trim thrust.
    """
    fdm = session.fdm
    fdm.suspend_integration()
    fdm.set_trim_status(True)
    try:
        hi = min(pos0 + _MAP_STEP_NORM, 1.0)
        lo = max(pos0 - _MAP_STEP_NORM, 0.0)
        t_hi = steady_thrust_lbf(session, hi)
        t_lo = steady_thrust_lbf(session, lo)
    finally:
        fdm.set_trim_status(False)
        fdm.resume_integration()
    gain = (t_hi - t_lo) / (hi * hi - lo * lo)
    return thrust0_lbf - gain * pos0 * pos0, gain


def trim_session(session: Session, cond: TrimCondition, with_thrust_map: bool = True) -> TrimPoint:
    """Trim ``session`` and describe the trim (the session is left trimmed when
    ``with_thrust_map`` is False; measuring the map disturbs the engine, so re-trim after)."""
    run_trim(session, cond)
    fdm = session.fdm
    point = dict(
        altitude_ft=cond.altitude_ft,
        speed_fps=cond.speed_fps,
        cg_shift_in=cond.cg_shift_in,
        mass_change_lb=cond.mass_change_lb,
        elevator_effectiveness=cond.elevator_effectiveness,
        h_ft=fdm[P.H_SL_FT],
        V_fps=fdm[P.VT_FPS],
        alpha_rad=fdm[P.ALPHA_RAD],
        theta_rad=fdm[P.THETA_RAD],
        q_rad_s=fdm[P.Q_RAD_SEC],
        gamma_rad=fdm[P.GAMMA_RAD],
        u_fps=fdm[P.U_FPS],
        w_fps=fdm[P.W_FPS],
        thrust_lbf=fdm[P.THRUST_LBS],
        elevator_deg=fdm[P.ELEVATOR_POS_DEG],
        pitch_trim_cmd_norm=fdm[P.PITCH_TRIM_CMD_NORM],
        throttle_cmd_norm=fdm[P.THROTTLE_CMD_NORM],
        mach=fdm[P.MACH],
        qbar_psf=fdm[P.QBAR_PSF],
        weight_lbs=fdm[P.WEIGHT_LBS],
        cg_x_in=fdm[P.CG_X_IN],
    )
    assert abs(point["elevator_deg"] - ELEVATOR_FULL_SCALE_DEG * point["pitch_trim_cmd_norm"]) < 1e-9
    if with_thrust_map:
        idle, gain = _thrust_map(session, 2.0 * point["throttle_cmd_norm"], point["thrust_lbf"])
        point.update(thrust_map_idle_lbf=idle, thrust_map_gain_lbf=gain)
        run_trim(session, cond)
    return TrimPoint(**point)


def trim(cond: TrimCondition | None = None) -> TrimPoint:
    """Trim a fresh session for ``cond`` (default: 15000 ft, 500 ft/s, nominal dynamics)."""
    cond = cond or TrimCondition()
    return trim_session(Session(dynamics=cond.dynamics), cond)
