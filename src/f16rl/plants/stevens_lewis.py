"""The thesis's own aircraft: the Stevens & Lewis low-fidelity F-16, longitudinal, compiled.

The thesis (Part I section III) flew the low-fidelity F-16 of Stevens & Lewis (*Aircraft Control
and Simulation*, 2nd ed., appendix A) as packaged by Russell (2003): this module states that
model's longitudinal motion (beta = p = r = phi = 0, the lateral states held at zero) and is the
plant "stevens-lewis" of :mod:`f16rl.plants.registry`. Every number and its source is listed in
``docs/stevens-lewis-f16.md``; in short:

- aerodynamics: Stevens & Lewis' tables CX(alpha, el), CZ(alpha) - 0.19 el/25, CM(alpha, el) and
  the damping derivatives CXq, CZq, Cmq(alpha), with their own interpolation (linear, the end
  segments extrapolated), alpha breakpoints -10..45 deg by 5, elevator -24..24 deg by 12;
- mass properties and geometry as Russell's plant has them: 636.94 slug, Jy 55814 slug ft^2,
  S 300 ft^2, cbar 11.32 ft, reference CG 0.35 cbar, CG 0.30 cbar (the value that reproduces the
  thesis's Table 1, see the doc); g = 32.17 ft/s^2 and Stevens & Lewis' atmosphere;
- thrust as the input (Russell's plant takes thrust in lbf, not a throttle), through a first-order
  1 s lag (the Stevens & Lewis engine's power lag for small changes, the project's ENGINE_LAG_S),
  1000..19000 lbf, 10000 lbf/s; the elevator actuator 20.2 rad/s first order, +/-25 deg, 60 deg/s.

The state the compiled functions integrate (absolute values, the model's units) is
``[vt ft/s, alpha rad, theta rad, q rad/s, h ft, thrust lbf, elevator deg]`` with inputs
``[thrust command lbf, elevator command deg]``; RK4 at 100 Hz (the thesis's integration of its
linear model). The plant reports the paper's 9-state deviation from its own trim in the units of
:mod:`f16rl.model.states`, like every plant. Trim and linearisation are this module's too
(:func:`trim`, :func:`linearise`): central differences of the same compiled derivatives into
the 9-state model, augmented as JSBSim's is (:func:`f16rl.aircraft.linearise.augment`).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from f16rl.aircraft.linearise import PERTURBED, STEP, augment
from f16rl.aircraft.modes import eigenmodes
from f16rl.errors import PlantError, TrimError
from f16rl.model import states as S
from f16rl.model.linear import LinearModel
from f16rl.model.trimfile import TrimPoint, linear_model_from
from f16rl.plants.base import Dynamics, Limits, Plant, Termination, checked_dynamics

# --- the aircraft (docs/stevens-lewis-f16.md says where each number comes from) ----------------
G_FPS2 = 32.17
MASS_SLUG = 636.94
JY_SLUG_FT2 = 55814.0
WING_AREA_FT2 = 300.0
CHORD_FT = 11.32
XCG_REF_CBAR = 0.35
XCG_CBAR = 0.30
#: the elevator actuator (Russell's plant): first-order lag, position and rate limits
ELEVATOR_LAG_RAD_S = 20.2
ELEVATOR_LIMIT_DEG = 25.0
ELEVATOR_RATE_LIMIT_DEG_S = 60.0
#: the thrust path: first-order lag (s), position limits (lbf) and rate limit (lbf/s)
THRUST_LAG_S = 1.0
THRUST_MIN_LBF = 1000.0
THRUST_MAX_LBF = 19000.0
THRUST_RATE_LIMIT_LBF_S = 10000.0

#: aerodynamic tables, rows alpha = -10, -5, ..., 45 deg; CX and CM columns el = -24, -12, 0, 12, 24 deg
CX_TABLE = np.array([
    [-.099, -.048, -.022, -.040, -.083], [-.081, -.038, -.020, -.038, -.073],
    [-.081, -.040, -.021, -.039, -.076], [-.063, -.021, -.004, -.025, -.072],
    [-.025, .016, .032, .006, -.046], [.044, .083, .094, .062, .012],
    [.097, .127, .128, .087, .024], [.113, .137, .130, .085, .025],
    [.145, .162, .154, .100, .043], [.167, .177, .161, .110, .053],
    [.174, .179, .155, .104, .047], [.166, .167, .138, .091, .040],
])
CM_TABLE = np.array([
    [.205, .081, -.046, -.174, -.259], [.168, .077, -.020, -.145, -.202],
    [.186, .107, -.009, -.121, -.184], [.196, .110, -.005, -.127, -.193],
    [.213, .110, -.006, -.129, -.199], [.251, .141, .010, -.102, -.150],
    [.245, .127, .006, -.097, -.160], [.238, .119, -.001, -.113, -.167],
    [.252, .133, .014, -.087, -.104], [.231, .108, .000, -.084, -.076],
    [.198, .081, -.013, -.069, -.041], [.192, .093, .032, -.006, -.005],
])
CZ_TABLE = np.array([.770, .241, -.100, -.416, -.731, -1.053, -1.366, -1.646, -1.917, -2.120, -2.248, -2.229])
#: the elevator's CZ slope: CZ = CZ_TABLE(alpha) - 0.19 el / 25
CZ_ELEVATOR_PER_DEG = -0.19 / 25.0
#: damping derivatives (per unit q cbar / 2 vt), rows alpha = -10..45 deg
CXQ_TABLE = np.array([-.267, -.110, .308, 1.34, 2.08, 2.91, 2.76, 2.05, 1.50, 1.49, 1.83, 1.21])
CZQ_TABLE = np.array([-8.80, -25.8, -28.9, -31.4, -31.2, -30.7, -27.7, -28.2, -29.0, -29.8, -38.3, -35.3])
CMQ_TABLE = np.array([-7.21, -5.40, -5.23, -5.26, -6.11, -6.64, -5.69, -6.00, -6.20, -6.40, -6.60, -6.00])

#: indices of the compiled state and input
VT, ALPHA, THETA, Q, H, THRUST, ELEVATOR = range(7)
N_X = 7
T_CMD, EL_CMD = range(2)
#: the parameter vector of the compiled functions (the dynamics a plant can change)
P_XCG, P_MASS, P_EFFECTIVENESS = range(3)
N_P = 3

_RAD2DEG = 180.0 / math.pi
_DEG2RAD = math.pi / 180.0


def model_digest() -> str:
    """SHA-256 of the model's tables and constants: the trim file's ``aircraft_digest``."""
    h = hashlib.sha256()
    for a in (CX_TABLE, CM_TABLE, CZ_TABLE, CXQ_TABLE, CZQ_TABLE, CMQ_TABLE):
        h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
    h.update(np.array([G_FPS2, MASS_SLUG, JY_SLUG_FT2, WING_AREA_FT2, CHORD_FT, XCG_REF_CBAR, XCG_CBAR,
                       ELEVATOR_LAG_RAD_S, ELEVATOR_LIMIT_DEG, ELEVATOR_RATE_LIMIT_DEG_S, THRUST_LAG_S,
                       THRUST_MIN_LBF, THRUST_MAX_LBF, THRUST_RATE_LIMIT_LBF_S, CZ_ELEVATOR_PER_DEG],
                      dtype="<f8").tobytes())
    return h.hexdigest()


def params_for(dynamics: Dynamics | None = None) -> np.ndarray:
    """The compiled functions' parameters for ``dynamics``: a CG shift moves the CG along the
    chord (inches of 12 cbar), a mass change adds mass (the pitch inertia stays: the model has
    no mass distribution), the elevator effectiveness scales the deflection the aerodynamics see."""
    d = dynamics or Dynamics()
    p = np.empty(N_P)
    p[P_XCG] = XCG_CBAR + d.cg_shift_in / (12.0 * CHORD_FT)
    p[P_MASS] = MASS_SLUG + d.mass_change_lb / G_FPS2
    p[P_EFFECTIVENESS] = d.elevator_effectiveness
    return p


# --- the compiled model ------------------------------------------------------------------------
_jit = nb.njit(cache=True, fastmath=False, nogil=True)


@_jit
def _segment(s, k_min, k_max):
    """Stevens & Lewis' breakpoint search: (k, j, |d|), the value row k + |d| (row j - row k)."""
    k = int(s)  # truncation toward zero, as Fortran's INT
    if k < k_min:
        k = k_min
    elif k > k_max:
        k = k_max
    d = s - k
    if d >= 0.0:
        return k, k + 1, d
    return k, k - 1, -d


@_jit
def _table1(a, alpha_deg):
    k, j, d = _segment(0.2 * alpha_deg, -1, 8)
    return a[k + 2] + d * (a[j + 2] - a[k + 2])


@_jit
def _table2(a, alpha_deg, el_deg):
    k, j, da = _segment(0.2 * alpha_deg, -1, 8)
    m, n, de = _segment(el_deg / 12.0, -1, 1)
    v = a[k + 2, m + 2] + da * (a[j + 2, m + 2] - a[k + 2, m + 2])
    w = a[k + 2, n + 2] + da * (a[j + 2, n + 2] - a[k + 2, n + 2])
    return v + (w - v) * de


@_jit
def atmosphere(h_ft, vt_fps):
    """(density slug/ft^3, Mach, dynamic pressure psf): Stevens & Lewis' ADC routine."""
    tfac = 1.0 - 0.703e-5 * h_ft
    temp_r = 390.0 if h_ft >= 35000.0 else 519.0 * tfac
    rho = 2.377e-3 * tfac**4.14
    return rho, vt_fps / math.sqrt(1.4 * 1716.3 * temp_r), 0.5 * rho * vt_fps * vt_fps


@_jit
def coefficients(x, p):
    """(CX, CZ, CM) in body axes at the state ``x`` (the elevator position is x[ELEVATOR])."""
    vt = x[VT]
    alpha_deg = x[ALPHA] * _RAD2DEG
    el = x[ELEVATOR] * p[P_EFFECTIVENESS]
    cq = 0.5 * CHORD_FT * x[Q] / vt
    cxt = _table2(CX_TABLE, alpha_deg, el) + cq * _table1(CXQ_TABLE, alpha_deg)
    czt = _table1(CZ_TABLE, alpha_deg) + CZ_ELEVATOR_PER_DEG * el + cq * _table1(CZQ_TABLE, alpha_deg)
    cmt = (_table2(CM_TABLE, alpha_deg, el) + czt * (XCG_REF_CBAR - p[P_XCG])
           + cq * _table1(CMQ_TABLE, alpha_deg))
    return cxt, czt, cmt


@_jit
def derivatives(x, u, p, out):
    """``out[:7] = dx/dt`` at state ``x`` with commands ``u``; returns the load factor nz (g)."""
    vt, alpha, theta, q, h = x[VT], x[ALPHA], x[THETA], x[Q], x[H]
    _, _, qbar = atmosphere(h, vt)
    cxt, czt, cmt = coefficients(x, p)
    mass = p[P_MASS]
    ca, sa = math.cos(alpha), math.sin(alpha)
    uu, ww = vt * ca, vt * sa
    qs = qbar * WING_AREA_FT2
    udot = -q * ww - G_FPS2 * math.sin(theta) + (qs * cxt + x[THRUST]) / mass
    wdot = q * uu + G_FPS2 * math.cos(theta) + qs * czt / mass
    out[VT] = (uu * udot + ww * wdot) / vt
    out[ALPHA] = (uu * wdot - ww * udot) / (uu * uu + ww * ww)
    out[THETA] = q
    out[Q] = qs * CHORD_FT * cmt / JY_SLUG_FT2
    out[H] = uu * math.sin(theta) - ww * math.cos(theta)
    t_cmd = min(max(u[T_CMD], THRUST_MIN_LBF), THRUST_MAX_LBF)
    out[THRUST] = min(max((t_cmd - x[THRUST]) / THRUST_LAG_S, -THRUST_RATE_LIMIT_LBF_S), THRUST_RATE_LIMIT_LBF_S)
    e_cmd = min(max(u[EL_CMD], -ELEVATOR_LIMIT_DEG), ELEVATOR_LIMIT_DEG)
    out[ELEVATOR] = min(max(ELEVATOR_LAG_RAD_S * (e_cmd - x[ELEVATOR]), -ELEVATOR_RATE_LIMIT_DEG_S),
                        ELEVATOR_RATE_LIMIT_DEG_S)
    return -qs * czt / (mass * G_FPS2)


@_jit
def rk4_step(x, u, p, dt, work):
    """One classic RK4 step of ``x`` in place with ``u`` held; ``work`` a (5, 7) scratch array."""
    k1, k2, k3, k4, xs = work[0], work[1], work[2], work[3], work[4]
    derivatives(x, u, p, k1)
    for i in range(N_X):
        xs[i] = x[i] + 0.5 * dt * k1[i]
    derivatives(xs, u, p, k2)
    for i in range(N_X):
        xs[i] = x[i] + 0.5 * dt * k2[i]
    derivatives(xs, u, p, k3)
    for i in range(N_X):
        xs[i] = x[i] + dt * k3[i]
    derivatives(xs, u, p, k4)
    for i in range(N_X):
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@_jit
def deviation(x, p, trim, work, out):
    """The paper's 9-state deviation of the absolute state ``x`` from ``trim`` (a 7-vector of
    the same layout) into ``out``; returns nz (g). gamma_dot = q - alpha_dot, alpha_dot from the
    forces at ``x`` (it does not depend on the commands: they act through the actuator states)."""
    u = work[4, :2]
    u[0] = x[THRUST]
    u[1] = x[ELEVATOR]
    xd = work[3]
    nz = derivatives(x, u, p, xd)
    out[S.H] = (x[H] - trim[H]) * S.FT_TO_M
    out[S.THETA] = (x[THETA] - trim[THETA]) * _RAD2DEG
    out[S.V] = (x[VT] - trim[VT]) * S.FT_TO_M
    out[S.ALPHA] = (x[ALPHA] - trim[ALPHA]) * _RAD2DEG
    out[S.Q] = (x[Q] - trim[Q]) * _RAD2DEG
    out[S.GAMMA] = ((x[THETA] - x[ALPHA]) - (trim[THETA] - trim[ALPHA])) * _RAD2DEG
    out[S.GAMMA_DOT] = (x[Q] - xd[ALPHA]) * _RAD2DEG
    out[S.T] = x[THRUST] - trim[THRUST]
    out[S.DELTA_E] = x[ELEVATOR] - trim[ELEVATOR]
    return nz


@_jit
def fly_open_loop(x0, u_dev, p, trim, dt, hold_gain_lbf_per_fps, out):
    """Fly ``len(u_dev)`` steps from ``x0`` with elevator commands ``trim + u_dev[:, 1]`` and the
    thrust command ``trim + u_dev[:, 0]`` plus the paper's velocity hold (``hold_gain`` lbf per
    ft/s of speed error; 0 for none); ``out[k]`` the 9-state deviation after step k. Returns the
    steps flown (fewer if the state became non-finite)."""
    x = x0.copy()
    work = np.zeros((5, N_X))
    u = np.zeros(2)
    n = u_dev.shape[0]
    for k in range(n):
        u[0] = trim[THRUST] + u_dev[k, 0] - hold_gain_lbf_per_fps * (x[VT] - trim[VT])
        u[1] = trim[ELEVATOR] + u_dev[k, 1]
        rk4_step(x, u, p, dt, work)
        deviation(x, p, trim, work, out[k])
        if not math.isfinite(x[VT] + x[ALPHA] + x[Q] + x[H]):
            return k + 1
    return n


# --- trim and linearisation ----------------------------------------------------------------------
@dataclass(frozen=True)
class Trimmed:
    """A trim of the model: the absolute 7-state, the commands that hold it, the parameters."""

    x: np.ndarray
    u: np.ndarray
    p: np.ndarray
    point: TrimPoint


def _level_state(alpha_rad, thrust_lbf, elevator_deg, h_ft, vt_fps):
    return np.array([vt_fps, alpha_rad, alpha_rad, 0.0, h_ft, thrust_lbf, elevator_deg])


def trim(altitude_ft: float = 15000.0, speed_fps: float = 500.0, dynamics: Dynamics | None = None) -> Trimmed:
    """Straight and level flight (gamma = 0, q = 0): alpha, thrust and elevator such that
    vt_dot = alpha_dot = q_dot = 0 (SciPy's MINPACK hybrid root finder); TrimError if none is
    found inside the model's limits."""
    from scipy.optimize import root

    dynamics = dynamics or Dynamics()
    where = f"h = {altitude_ft:g} ft, V = {speed_fps:g} ft/s"
    if not (math.isfinite(altitude_ft) and math.isfinite(speed_fps)) or speed_fps <= 0:
        raise TrimError(f"cannot trim {where}: altitude and speed must be finite, speed > 0")
    p = params_for(dynamics)
    out = np.zeros(N_X)

    def residual(z):
        x = _level_state(z[0], z[1], z[2], altitude_ft, speed_fps)
        derivatives(x, x[THRUST:], p, out)
        # scaled so that each residual is O(1) at a 1 % miss
        return [out[VT], out[ALPHA] * _RAD2DEG, out[Q] * _RAD2DEG]

    try:
        with np.errstate(all="ignore"):
            sol = root(residual, [math.radians(4.0), 2000.0, -2.0], method="hybr", options={"xtol": 1e-13})
            alpha, thrust, el = (float(v) for v in sol.x)
            res = residual(sol.x)
    except (ZeroDivisionError, OverflowError, ValueError) as exc:  # a condition the model's tables cannot hold
        raise TrimError(f"cannot trim straight and level flight at {where}: {type(exc).__name__} in the model "
                        f"({exc})") from None
    if not sol.success or max(abs(r) for r in res) > 1e-8:
        raise TrimError(f"cannot trim straight and level flight at {where}: no equilibrium found")
    if not (THRUST_MIN_LBF <= thrust <= THRUST_MAX_LBF):
        raise TrimError(f"cannot trim straight and level flight at {where}: needs {thrust:.0f} lbf of thrust, "
                        f"outside {THRUST_MIN_LBF:.0f}..{THRUST_MAX_LBF:.0f}")
    if abs(el) > ELEVATOR_LIMIT_DEG or not -10.0 <= math.degrees(alpha) <= 45.0:
        raise TrimError(f"cannot trim straight and level flight at {where}: elevator {el:.1f} deg or alpha "
                        f"{math.degrees(alpha):.1f} deg outside the model's tables")
    x = _level_state(alpha, thrust, el, altitude_ft, speed_fps)
    _, mach, qbar = atmosphere(altitude_ft, speed_fps)
    point = TrimPoint(
        altitude_ft=float(altitude_ft), speed_fps=float(speed_fps), cg_shift_in=dynamics.cg_shift_in,
        mass_change_lb=dynamics.mass_change_lb, elevator_effectiveness=dynamics.elevator_effectiveness,
        h_ft=float(altitude_ft), V_fps=float(speed_fps), alpha_rad=alpha, theta_rad=alpha, q_rad_s=0.0,
        gamma_rad=0.0, u_fps=speed_fps * math.cos(alpha), w_fps=speed_fps * math.sin(alpha), thrust_lbf=thrust,
        elevator_deg=el, pitch_trim_cmd_norm=el / ELEVATOR_LIMIT_DEG,
        throttle_cmd_norm=float("nan"),  # the model takes thrust, not a throttle
        mach=float(mach), qbar_psf=float(qbar), weight_lbs=float(p[P_MASS] * G_FPS2),
        cg_x_in=float(p[P_XCG] * CHORD_FT * 12.0),  # aft of the mean aerodynamic chord's leading edge
    )
    return Trimmed(x=x, u=x[THRUST:].copy(), p=p, point=point)


def _absolute(t: Trimmed, dx: dict) -> np.ndarray:
    """The trim plus a 9-state deviation (only the independent states: h theta V alpha q T de)."""
    x = t.x.copy()
    x[H] += dx.get(S.H, 0.0) / S.FT_TO_M
    x[THETA] += math.radians(dx.get(S.THETA, 0.0))
    x[VT] += dx.get(S.V, 0.0) / S.FT_TO_M
    x[ALPHA] += math.radians(dx.get(S.ALPHA, 0.0))
    x[Q] += math.radians(dx.get(S.Q, 0.0))
    x[THRUST] += dx.get(S.T, 0.0)
    x[ELEVATOR] += dx.get(S.DELTA_E, 0.0)
    return x


def measured_rows(t: Trimmed, dx: dict) -> np.ndarray:
    """[h_dot m/s, V_dot m/s^2, alpha_dot deg/s, q_dot deg/s^2] at trim + dx (the paper's units)."""
    out = np.zeros(N_X)
    derivatives(_absolute(t, dx), t.u, t.p, out)
    return np.array([out[H] * S.FT_TO_M, out[VT] * S.FT_TO_M, out[ALPHA] * _RAD2DEG, out[Q] * _RAD2DEG])


def linearise(t: Trimmed) -> LinearModel:
    """The paper's 9-state model at the trim ``t``: central differences of the compiled
    derivatives with the JSBSim linearisation's half-steps, augmented the same way."""
    A = np.zeros((S.N_STATES, S.N_STATES))
    rows = [S.H, S.V, S.ALPHA, S.Q]
    for j in PERTURBED:
        d = STEP[j]
        A[rows, j] = (measured_rows(t, {j: d}) - measured_rows(t, {j: -d})) / (2.0 * d)
    A, B = augment(A, engine_lag_s=THRUST_LAG_S, elevator_lag_rad_s=ELEVATOR_LAG_RAD_S)
    meta = {
        "method": "central differences of the compiled Stevens & Lewis derivatives",
        "steps": {S.STATE_NAMES[j]: STEP[j] for j in PERTURBED},
        "trim_residual": dict(zip(("h_dot_mps", "V_dot_mps2", "alpha_dot_deg_s", "q_dot_deg_s2"),
                                  measured_rows(t, {}).tolist())),
        "engine_lag_s": THRUST_LAG_S,
        "elevator_lag_rad_s": ELEVATOR_LAG_RAD_S,
    }
    return linear_model_from(t.point, A, B, meta, description="Stevens & Lewis F-16 (low fidelity, Russell 2003)")


def operating_point(cond):
    """Trim, linearisation and modes at ``cond`` (an :class:`f16rl.aircraft.trim.TrimCondition`)
    as the JSBSim path's :class:`f16rl.aircraft.operating.OperatingPoint`; TrimError if none."""
    from f16rl.aircraft.operating import OperatingPoint

    t = trim(cond.altitude_ft, cond.speed_fps, Dynamics(cond.elevator_effectiveness, cond.cg_shift_in,
                                                         cond.mass_change_lb))
    model = linearise(t)
    return OperatingPoint(cond, t.point, model, eigenmodes(model), model_digest())


def trim_data(name: str, t: Trimmed, model: LinearModel) -> dict:
    """A trim file's contents for this aircraft (f16rl.model.trimfile's format, no timestamps)."""
    from f16rl.model import trimfile

    meta = {
        "aircraft": "stevens-lewis",
        "elevator_actuator": {"lag_rad_s": ELEVATOR_LAG_RAD_S, "rate_limit_deg_s": ELEVATOR_RATE_LIMIT_DEG_S,
                              "limit_deg": ELEVATOR_LIMIT_DEG},
        "engine": {"lag_s": THRUST_LAG_S, "thrust_limits_lbf": [THRUST_MIN_LBF, THRUST_MAX_LBF],
                   "thrust_rate_limit_lbf_s": THRUST_RATE_LIMIT_LBF_S, "input": "thrust command, lbf"},
        "xcg_cbar": float(t.p[P_XCG]),
        "generated_by": "f16rl trim --aircraft stevens-lewis",
    }
    return trimfile.to_dict(name, t.point, model, eigenmodes(model), "none (not a JSBSim aircraft)",
                            model_digest(), meta)


# --- the plant -----------------------------------------------------------------------------------
class StevensLewisPlant(Plant):
    """The Stevens & Lewis F-16 at its own trim, stepped by the compiled RK4 at 100 Hz.

    It re-trims itself (milliseconds, no files) at every reset with the dynamics then in effect,
    at the condition of the trim it was given (altitude and speed), so the state is zero at the
    trim of the aircraft flown, as on JSBSim. Stepped through :meth:`step` (the plain loop)."""

    name = "stevens-lewis"
    stepping = "python"

    def __init__(self, altitude_ft: float = 15000.0, speed_fps: float = 500.0, dynamics: Dynamics | None = None,
                 limits: Limits | None = None) -> None:
        self._altitude_ft = float(altitude_ft)
        self._speed_fps = float(speed_fps)
        self.limits = limits or Limits()
        self._dynamics = dynamics or Dynamics()
        self._trims: dict = {}
        self._x = np.zeros(N_X)
        self._u = np.zeros(2)
        self._work = np.zeros((5, N_X))
        self._dev = np.zeros(S.N_STATES)
        self._hold = S.VELOCITY_HOLD_GAIN_LBF_PER_MPS
        self.reset()

    def _trim_for(self, dynamics: Dynamics) -> Trimmed:
        t = self._trims.get(dynamics)
        if t is None:
            t = self._trims[dynamics] = trim(self._altitude_ft, self._speed_fps, dynamics)
        return t

    def reset(self, dynamics: Dynamics | None = None) -> np.ndarray:
        if dynamics is not None:
            self._dynamics = checked_dynamics(dynamics)
        t = self._trim_for(self._dynamics)
        self.trimmed = t
        self.trim_point = t.point
        self._trim_x = t.x
        self._p = t.p.copy()
        self._x[:] = t.x
        self._dev[:] = 0.0
        self._nz = 1.0
        self._time_s = 0.0
        self._termination = Termination.NONE
        return np.zeros(S.N_STATES)

    def step(self, u) -> np.ndarray:
        t_dev, de_dev = float(u[0]), float(u[1])
        if not -1e300 < t_dev + de_dev < 1e300:
            raise PlantError(f"non-finite action {u!r}")
        self._u[0] = self._trim_x[THRUST] + t_dev
        self._u[1] = self._trim_x[ELEVATOR] + de_dev
        rk4_step(self._x, self._u, self._p, self.dt_s, self._work)
        self._nz = deviation(self._x, self._p, self._trim_x, self._work, self._dev)
        self._time_s += self.dt_s
        if self._termination == Termination.NONE:
            self._termination = self._check()
        return self._dev.copy()

    def _check(self) -> Termination:
        lim, x = self.limits, self._x
        if not (math.isfinite(float(np.sum(self._dev))) and math.isfinite(self._nz)):
            return Termination.NON_FINITE
        if x[H] * S.FT_TO_M <= lim.h_min_m:
            return Termination.GROUND
        if not lim.alpha_min_deg <= x[ALPHA] * _RAD2DEG <= lim.alpha_max_deg:
            return Termination.ALPHA_LIMIT
        if not lim.nz_min_g <= self._nz <= lim.nz_max_g:
            return Termination.LOAD_FACTOR
        if not lim.v_min_mps <= x[VT] * S.FT_TO_M <= lim.v_max_mps:
            return Termination.SPEED
        return Termination.NONE

    def set_dynamics(self, dynamics: Dynamics) -> None:
        self._dynamics = checked_dynamics(dynamics)
        self._p = params_for(dynamics)

    @property
    def state(self) -> np.ndarray:
        return self._dev.copy()

    @property
    def termination(self) -> Termination:
        return self._termination

    @property
    def dynamics(self) -> Dynamics:
        return self._dynamics

    @property
    def time_s(self) -> float:
        """Time since the last reset, s."""
        return self._time_s

    @property
    def absolute_state(self) -> np.ndarray:
        """The compiled model's absolute state [vt ft/s, alpha rad, theta rad, q rad/s, h ft, thrust lbf,
        elevator deg] (a copy)."""
        return self._x.copy()


def make_stevens_lewis_plant(*, trim=None, dynamics: Dynamics | None = None, **options) -> StevensLewisPlant:
    """The registry's factory: flies at the condition (altitude, speed) of ``trim`` (a loaded trim,
    a trim file's path, a TrimPoint, or None: 15000 ft, 500 ft/s) and trims itself there."""
    from pathlib import Path

    if isinstance(trim, LinearModel):
        raise PlantError("the stevens-lewis plant needs a trim condition (trim file or TrimPoint), not a LinearModel")
    if isinstance(trim, (str, Path)):
        from f16rl.model.trimfile import load_trim

        trim = load_trim(trim)
    if trim is None:
        return StevensLewisPlant(dynamics=dynamics, **options)
    point = getattr(trim, "point", trim)
    try:
        alt, speed = float(point.altitude_ft), float(point.speed_fps)
    except AttributeError:
        raise PlantError(f"the stevens-lewis plant needs a trim file or TrimPoint, got {type(trim).__name__}") from None
    return StevensLewisPlant(alt, speed, dynamics=dynamics, **options)
