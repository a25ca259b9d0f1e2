"""Design of the classical cascade with python-control on the project's linear model.

Method (successive loop closure, inner loop first, loop shaping at a chosen crossover):

* Plant: the minimal 7-state realisation (:func:`f16rl.model.forms.minimal`) of the trim's
  linear model with the velocity hold closed (``T_cmd = -K_v V``, as every controller flies),
  input ``delta_e_cmd``; it includes the elevator actuator (20.2 rad/s) and the engine lag.
* Loops in level order, each on the plant with the loops inside it closed:

  ====== ==============================  ====================================================
  loop   law                              compensator
  ====== ==============================  ====================================================
  q      PI, no rate feedback             ``k (1 + w_i/s)``, ``w_i = q_integral_ratio * w_c``
  gamma  P + gamma_dot rate feedback      ``k (1 + tau s)`` (gamma_dot = s gamma)
  h      P + gamma rate feedback          ``k (1 + tau s)`` (gamma = h_dot / V)
  ====== ==============================  ====================================================

  Integral action in the gamma and h loops is available (``*_integral_ratio``); the default
  has it in the q loop only, which finds the trim elevator, so a constant altitude
  reference is held without error. The rate-feedback time constant ``tau`` is the smallest
  that brings the phase at the crossover to ``phase_margin_deg`` (none if the loop has it
  already); ``|k|`` then puts the gain crossover at ``w_c``; the sign of ``k`` puts the
  loop's phase at ``w_c`` in (-180, 0] deg (the elevator loop's gains are negative:
  trailing edge down pitches the nose down).
* Crossovers: ``w_c(q) = crossover_q_rad_s``, each outer loop ``separation`` times slower.
* Per loop, with the loops inside it closed: the broken-loop transfer function at the loop's
  command, ``L = (kp + ki/s) G_obs + kd G_damp``, gives the gain and phase margins
  (``control.stability_margins`` on the frequency response over 1e-4 .. 1e3 rad/s, or up to
  the Nyquist frequency at 100 Hz; the gain margin is the upper one, the smallest gain
  increase that destabilises; ``lower_gain_margin_db`` is the largest decrease, for a
  conditionally stable loop); the closed loop from the loop's reference to its variable
  gives the bandwidth (``control.bandwidth``, -3 dB, on its transfer function without cancelling
  pole/zero pairs: the q loop alone leaves theta + I_q an unobservable mode at s = 0). The margins
  of the loop as flown (the law at 100 Hz on the plant's RK4 step, integrator
  ``I += e dt``) are reported beside them (``*_100hz``).
* Accepted when the whole cascade is asymptotically stable, continuous and at 100 Hz, and
  every loop has at least ``min_phase_margin_deg`` and ``min_gain_margin_db`` (both ways,
  both forms); else :class:`~f16rl.errors.ConfigError`.

Only the linear model enters: the design is never tuned on the validation tasks (they
report how it flies). Command limits are the hierarchy's command ranges: the learning
config's action domains (``discretisation.delta_e``, ``.q``, ``.gamma``), passed in by the caller
(``f16rl.learning.config.command_limits``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from f16rl.classical.loops import FORMAT, N_LOOPS, ClassicalLoops, loops_from_dict, read_design_toml
from f16rl.errors import ConfigError
from f16rl import settings as S
from f16rl.fileio import write_text_atomic
from f16rl.hierarchy import LEVELS
from f16rl.model import forms, states
from f16rl.model.linear import LinearModel, rk4_step
from f16rl.settings import Where

METHOD = ("successive loop closure, inner loop first: per loop the gain that puts the crossover at "
          "the chosen frequency, rate feedback for the chosen phase margin (python-control, linear model only)")

#: rate-feedback state per loop, level order: none for q, gamma_dot for gamma, gamma for h
RATE_FEEDBACK: tuple[int | None, ...] = (None, states.GAMMA_DOT, states.GAMMA)


@dataclass(frozen=True)
class DesignSpec:
    """The design's choices (written to the [design] table of the TOML)."""

    crossover_q_rad_s: float = 5.0  # q loop crossover: a quarter of the 20.2 rad/s elevator actuator
    separation: float = 3.0  # crossover ratio inner/outer (q : gamma = gamma : h)
    phase_margin_deg: float = 60.0  # target at each crossover, reached with rate feedback (gamma, h)
    q_integral_ratio: float = 0.2  # PI zero of each loop, x its crossover (0: no integral action)
    gamma_integral_ratio: float = 0.0
    h_integral_ratio: float = 0.0
    min_phase_margin_deg: float = 45.0  # acceptance, every loop, continuous and 100 Hz
    min_gain_margin_db: float = 6.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            object.__setattr__(self, f.name, S.check_value(S.Num(0.0), v, f"design.{f.name}"))
        if self.crossover_q_rad_s <= 0.0 or self.separation < 1.0:
            raise ConfigError("design.crossover_q_rad_s must be > 0 and design.separation >= 1")
        if not 0.0 < self.phase_margin_deg < 90.0:
            raise ConfigError(f"design.phase_margin_deg must be in (0, 90) (got {self.phase_margin_deg:g})")

    def crossovers(self) -> tuple[float, ...]:
        """Target gain crossover per loop, level order (rad/s)."""
        return tuple(self.crossover_q_rad_s / self.separation ** i for i in range(N_LOOPS))

    def integral_ratios(self) -> tuple[float, ...]:
        return (self.q_integral_ratio, self.gamma_integral_ratio, self.h_integral_ratio)


@dataclass(frozen=True)
class LoopMargins:
    """Margins of one loop, broken at its command with the inner loops closed."""

    gain_margin_db: float  # upper: smallest gain increase that destabilises; inf if none
    lower_gain_margin_db: float  # largest gain decrease that destabilises (<= 0 dB); -inf if none
    phase_margin_deg: float
    crossover_rad_s: float  # gain crossover |L| = 1
    phase_crossover_rad_s: float  # of the upper gain margin; nan without one
    bandwidth_rad_s: float  # closed loop reference -> variable, -3 dB
    gain_margin_db_100hz: float  # the same loop as flown at 100 Hz (law + RK4 step), upper
    phase_margin_deg_100hz: float
    crossover_rad_s_100hz: float


@dataclass(frozen=True)
class ClassicalDesign:
    loops: ClassicalLoops
    margins: tuple[LoopMargins, ...]  # level order
    spec: DesignSpec
    trim_name: str
    aircraft_digest: str = ""

    def margin(self, name: str) -> LoopMargins:
        return self.margins[[lay.name for lay in LEVELS].index(name)]


# -- loop algebra (continuous and discrete share it) -------------------------------------

@dataclass(frozen=True)
class Plant:
    """x_dot (or x+) = A x + B u, y = C x with the 9 paper states as outputs; one input.
    ``dt`` None: continuous."""

    A: np.ndarray
    B: np.ndarray  # (n, 1)
    C: np.ndarray  # (9, n)
    dt: float | None


def design_plant(model: LinearModel, dt_s: float | None = None) -> Plant:
    """The minimal realisation with the velocity hold closed, input delta_e_cmd.

    ``dt_s``: the RK4 step at that rate with the thrust command held over the step, as the
    plant is flown; None: continuous.
    """
    A7, B7, C, _ = forms.minimal_matrices(model)
    hold = -states.VELOCITY_HOLD_GAIN_LBF_PER_MPS * C[[states.V]]  # T_cmd = hold @ x7
    if dt_s is None:
        return Plant(A7 + B7[:, [states.T_CMD]] @ hold, B7[:, [states.DELTA_E_CMD]], C, None)
    phi, gam = rk4_step(A7, B7, dt_s)
    return Plant(phi + gam[:, [states.T_CMD]] @ hold, gam[:, [states.DELTA_E_CMD]], C, float(dt_s))


def _integrator(p: Plant) -> tuple[float, float]:
    """(coefficient on I, on e) of the integrator row: I_dot = e, or I+ = I + dt e."""
    return (0.0, 1.0) if p.dt is None else (1.0, p.dt)


def broken_loop(p: Plant, kp: float, ki: float, kd: float, obs: int, damp: int):
    """L of the loop broken at its command (negative feedback: closing it gives 1 + L)."""
    import control

    Co, Cd = p.C[[obs]], p.C[[damp]]
    n = p.A.shape[0]
    if ki == 0.0:
        A, B, C = p.A, p.B, kp * Co + kd * Cd
    else:
        a_i, b_i = _integrator(p)
        A = np.block([[p.A, np.zeros((n, 1))], [-b_i * Co, np.full((1, 1), a_i)]])
        B = np.vstack([p.B, [[0.0]]])
        C = np.hstack([kp * Co + kd * Cd, [[-ki]]])
    return control.ss(A, B, C, 0.0, dt=0 if p.dt is None else p.dt)


def close_loop(p: Plant, kp: float, ki: float, kd: float, obs: int, damp: int) -> Plant:
    """The plant seen from the loop's reference (input r, the same 9 outputs)."""
    Co, Cd = p.C[[obs]], p.C[[damp]]
    K = kp * Co + kd * Cd
    if ki == 0.0:
        return Plant(p.A - p.B @ K, p.B * kp, p.C, p.dt)
    a_i, b_i = _integrator(p)
    A = np.block([[p.A - p.B @ K, p.B * ki], [-b_i * Co, np.full((1, 1), a_i)]])
    B = np.vstack([p.B * kp, [[b_i]]])
    C = np.hstack([p.C, np.zeros((p.C.shape[0], 1))])
    return Plant(A, B, C, p.dt)


#: frequency band of the margins, rad/s: below it only the altitude/density mode lives (periods
#: of hours); above it (continuous) the polynomial method finds round-off crossings
MARGIN_BAND_RAD_S = (1e-4, 1e3)
MARGIN_POINTS = 1500


def margin_grid(dt_s: float | None = None) -> np.ndarray:
    """The frequencies the margins are evaluated on (up to just below Nyquist when discrete)."""
    lo, hi = MARGIN_BAND_RAD_S
    if dt_s:
        hi = min(hi, 0.999 * math.pi / dt_s)
    return np.logspace(math.log10(lo), math.log10(hi), MARGIN_POINTS)


def stability_margins(L) -> tuple[float, float, float, float, float]:
    """(upper gain margin dB, lower gain margin dB, phase margin deg, gain crossover rad/s,
    phase crossover of the upper margin rad/s) of the loop transfer function ``L``.

    ``control.stability_margins`` on the frequency response over :func:`margin_grid`
    (``control.frd``), for the continuous and the 100 Hz loop alike: the polynomial method
    reports round-off crossings at 1e8 rad/s and at s = 0 for these loops, and is fragile for
    a 100 Hz loop whose poles and zeros crowd z = 1.
    """
    import control

    L = control.frd(L, margin_grid(L.dt if L.isdtime(strict=True) else None))
    gm, pm, _sm, wpc, wgc, _wms = (np.atleast_1d(np.asarray(v, dtype=float))
                                   for v in control.stability_margins(L, returnall=True))
    up = gm > 1.0
    down = (gm < 1.0) & (gm > 0.0)
    if up.any():
        i = int(np.argmin(np.where(up, gm, np.inf)))
        gm_up, w_up = 20.0 * math.log10(gm[i]), float(wpc[i])
    else:
        gm_up, w_up = math.inf, math.nan
    gm_down = 20.0 * math.log10(gm[down].max()) if down.any() else -math.inf
    if pm.size == 0:
        raise ConfigError("a loop of the classical design never crosses 0 dB")
    j = int(np.argmin(pm))
    return gm_up, gm_down, float(pm[j]), float(wgc[j]), w_up


def _response(p: Plant, gains, obs: int, damp: int, w: float) -> complex:
    return complex(np.squeeze(broken_loop(p, *gains, obs, damp)(1j * w)))


def _phase_margin_at(z: complex) -> float:
    """180 deg + the phase of z, in (-180, 180]: the phase margin if |L| = 1 there."""
    return 180.0 + math.degrees(math.atan2(z.imag, z.real))


def design_loop(p: Plant, obs: int, rate: int | None, wc: float, integral_ratio: float,
                phase_margin_deg: float) -> tuple[float, float, float]:
    """(kp, ki, kd) of one loop on plant ``p`` (see the module docstring)."""
    from scipy.optimize import brentq

    wi = integral_ratio * wc
    damp = obs if rate is None else rate
    z0 = _response(p, (1.0, wi, 0.0), obs, damp, wc)
    if not (abs(z0) > 0.0 and math.isfinite(abs(z0))):
        raise ConfigError(f"the loop observing {states.STATE_NAMES[obs]} has no gain at {wc:g} rad/s")
    sign = 1.0 if z0.imag <= 0.0 else -1.0  # phase of sign * L in (-180, 0]

    def pm(tau: float) -> float:
        return _phase_margin_at(sign * _response(p, (1.0, wi, tau), obs, damp, wc))

    tau = 0.0
    if rate is not None and pm(0.0) < phase_margin_deg:
        hi = 1e-3
        while pm(hi) < phase_margin_deg:
            hi *= 2.0
            if hi > 1e6:
                raise ConfigError(f"rate feedback cannot give the loop observing {states.STATE_NAMES[obs]} "
                                  f"{phase_margin_deg:g} deg phase margin at {wc:g} rad/s")
        tau = brentq(lambda t: pm(t) - phase_margin_deg, 0.0, hi, xtol=1e-14, rtol=1e-12)
    k = sign / abs(_response(p, (1.0, wi, tau), obs, damp, wc))
    gains = (k, k * wi + 0.0, k * tau + 0.0)  # + 0.0: no negative zeros in the file
    if not all(math.isfinite(g) for g in gains):  # a gain too small to invert (a subnormal B)
        raise ConfigError(f"the loop observing {states.STATE_NAMES[obs]} has no usable gain at {wc:g} rad/s "
                          f"(it would need kp = {k:g})")
    return gains


def minimal_transfer_function(sys):
    """SISO ``sys`` as a transfer function without its cancelling pole/zero pairs.

    Built from the poles and the invariant zeros (accurate where a state-space to polynomial
    conversion is not: the q loop alone has a near-origin pole/zero pair the DC gain is
    sensitive to, and an exact pole/zero pair at s = 0, theta + I_q, that no output sees);
    the gain matches ``sys`` at 1 rad/s.
    """
    import control

    poles = list(np.linalg.eigvals(sys.A))
    zeros = []
    for z in np.atleast_1d(control.zeros(sys)):
        if not np.isfinite(z) or abs(z) > 1e6:  # an infinite zero, computed as a huge finite one
            continue
        j = int(np.argmin([abs(p - z) for p in poles]))
        if abs(poles[j] - z) < 1e-6 * max(1.0, abs(z)):
            poles.pop(j)  # a mode this input-output pair does not see
        else:
            zeros.append(z)
    num = np.real(np.atleast_1d(np.poly(zeros))) if zeros else np.ones(1)
    den = np.real(np.poly(poles))
    k = complex(np.squeeze(sys(1j))) / (np.polyval(num, 1j) / np.polyval(den, 1j))
    return control.tf(k.real * num, den)


def _bandwidth(p: Plant, obs: int) -> float:
    """-3 dB bandwidth of reference -> observed variable (``control.bandwidth``)."""
    import control

    return float(control.bandwidth(minimal_transfer_function(control.ss(p.A, p.B, p.C[[obs]], 0.0))))


def loop_margins(model: LinearModel, loops: ClassicalLoops) -> tuple[LoopMargins, ...]:
    """Margins of each loop of ``loops`` on ``model`` (inner loops closed), level order."""
    out = []
    pc, pd = design_plant(model), design_plant(model, loops.dt_s)
    for level in range(N_LOOPS):
        g = (float(loops.kp[level]), float(loops.ki[level]), float(loops.kd[level]))
        obs, damp = int(loops.observed[level]), int(loops.damping[level])
        gm, gm_low, pm, wgc, wpc = stability_margins(broken_loop(pc, *g, obs, damp))
        gmd, _, pmd, wgcd, _ = stability_margins(broken_loop(pd, *g, obs, damp))
        pc, pd = close_loop(pc, *g, obs, damp), close_loop(pd, *g, obs, damp)
        out.append(LoopMargins(gm, gm_low, pm, wgc, wpc, _bandwidth(pc, obs), gmd, pmd, wgcd))
    return tuple(out)


def cascade(model: LinearModel, loops: ClassicalLoops, dt_s: float | None = None) -> Plant:
    """The whole cascade, input h_ref, outputs the 9 paper states; continuous or at ``dt_s``."""
    p = design_plant(model, dt_s)
    for level in range(N_LOOPS):
        p = close_loop(p, float(loops.kp[level]), float(loops.ki[level]), float(loops.kd[level]),
                       int(loops.observed[level]), int(loops.damping[level]))
    return p


def design(model: LinearModel, spec: DesignSpec | None = None, *, limits: tuple[float, ...], trim_name: str = "",
           aircraft_digest: str = "") -> ClassicalDesign:
    """Design the three loops on ``model`` (see the module docstring); ConfigError if the
    result is unstable or misses the margins of ``spec``. ``limits``: each loop's command range,
    level order (delta_e deg, q deg/s, gamma deg): the learning config's action domains,
    ``f16rl.learning.config.command_limits`` (passed in: classical sits below learning).

    The model is a user's (``f16rl design --trim FILE``): the design runs under np.errstate, so
    a model it cannot design for is the one-line ConfigError, never numpy RuntimeWarnings before
    it (every result is checked: non-finite gains, poles or margins fail those checks)."""
    with np.errstate(all="ignore"):
        try:
            return _design(model, spec, limits=limits, trim_name=trim_name, aircraft_digest=aircraft_digest)
        except (np.linalg.LinAlgError, ValueError) as exc:  # ValueError: e.g. scipy refusing a NaN matrix
            if isinstance(exc, ConfigError):
                raise
            raise ConfigError(f"the classical design fails on this linear model ({type(exc).__name__}: {exc})") \
                from None


def _design(model: LinearModel, spec: DesignSpec | None, *, limits: tuple[float, ...], trim_name: str,
            aircraft_digest: str) -> ClassicalDesign:
    spec = spec or DesignSpec()
    p = design_plant(model)
    gains, damping = [], []
    for level, (wc, ratio) in enumerate(zip(spec.crossovers(), spec.integral_ratios())):
        obs, rate = LEVELS[level].observed_index, RATE_FEEDBACK[level]
        damp = obs if rate is None else rate  # no rate feedback: kd = 0, damping = observed
        g = design_loop(p, obs, rate, wc, ratio, spec.phase_margin_deg)
        gains.append(g)
        damping.append(damp)
        p = close_loop(p, *g, obs, damp)
    kp, ki, kd = (np.array(v) for v in zip(*gains))
    i_limit = np.array([ClassicalLoops.integrator_limit(float(ki[i]), limits[i]) for i in range(N_LOOPS)])
    loops = ClassicalLoops(kp=kp, ki=ki, kd=kd, damping=np.array(damping), limit=np.array(limits),
                           i_limit=i_limit)
    poles_c = np.linalg.eigvals(cascade(model, loops).A)
    poles_d = np.linalg.eigvals(cascade(model, loops, loops.dt_s).A)
    if not np.all(poles_c.real < 0.0) or not np.all(np.abs(poles_d) < 1.0):
        raise ConfigError("the classical design is unstable on this linear model "
                          f"(largest closed-loop pole real part {float(poles_c.real.max()):.3g} 1/s)")
    margins = loop_margins(model, loops)
    for lay, m in zip(LEVELS, margins):
        pm = min(m.phase_margin_deg, m.phase_margin_deg_100hz)
        gm = min(m.gain_margin_db, m.gain_margin_db_100hz, -m.lower_gain_margin_db)
        if not (pm >= spec.min_phase_margin_deg and gm >= spec.min_gain_margin_db):
            raise ConfigError(
                f"the classical design misses its margins on this linear model: loop {lay.name} has "
                f"phase margin {pm:.1f} deg (min {spec.min_phase_margin_deg:g}), gain margin {gm:.1f} dB "
                f"(min {spec.min_gain_margin_db:g})"
            )
    return ClassicalDesign(loops, margins, spec, trim_name, aircraft_digest)


def design_for_trim(trim_path=None, spec: DesignSpec | None = None, *, limits: tuple[float, ...]) -> ClassicalDesign:
    """Load a trim file (default: the committed trim) and design for its linear model."""
    from f16rl.model.trimfile import load_trim

    trim = load_trim(trim_path)
    return design(trim.linear_model, spec, limits=limits, trim_name=trim.name, aircraft_digest=trim.aircraft_digest)


# -- TOML ---------------------------------------------------------------------------------

def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    return json.dumps(str(v))


HEADER = """\
# Classical cascaded altitude hold (h -> gamma_ref -> q_ref -> delta_e_cmd) for the trim below,
# designed with python-control on the project's linear model ONLY (f16rl.classical.design):
# the validation tasks were not used to tune it, they report how it flies (docs/classical.md).
# Regenerate with: f16rl design [--trim FILE] --out FILE
#
# The law per loop (f16rl.classical.loops.ClassicalLoops.loop_step), every 10 ms:
#   e = r - x[observed];  u = clip((kp*e + ki*I) - kd*x[damping], +-limit);  I = clip(I + e*dt, +-i_limit)
# States and commands are deviations from trim in the units of f16rl.model.states (h m, gamma deg,
# q deg/s, delta_e deg). Margins: the loop broken at its command with the inner loops closed,
# continuous (design) and as flown at 100 Hz (*_100hz); bandwidth: reference -> variable, -3 dB.
"""


def dumps_design(d: ClassicalDesign) -> str:
    lines = [HEADER.rstrip("\n"), "",
             f"format = {_toml_value(FORMAT)}",
             f"trim = {_toml_value(d.trim_name)}",
             f"aircraft_digest = {_toml_value(d.aircraft_digest)}",
             f"dt_s = {_toml_value(d.loops.dt_s)}", "",
             "[design]",
             f"method = {_toml_value(METHOD)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(d.spec).items()]
    targets = d.spec.crossovers()
    for lay, m in zip(LEVELS, d.margins):
        lines += ["", f"[loops.{lay.name}]",
                  f"# {lay.observed} ({lay.observed_unit}) -> {lay.command_name} ({lay.commanded_unit}); "
                  f"crossover target {targets[lay.level]:.6g} rad/s"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in d.loops.loop_table(lay.level).items()]
        lines += [f"{k} = {_toml_value(v)}" for k, v in asdict(m).items()]
    return "\n".join(lines) + "\n"


def design_to_dict(d: ClassicalDesign) -> dict:
    """JSON-friendly dict (``f16rl design --json``; non-finite margins as strings)."""
    def num(v):
        return v if math.isfinite(v) else str(v)
    return {
        "format": FORMAT, "trim": d.trim_name, "aircraft_digest": d.aircraft_digest, "dt_s": d.loops.dt_s,
        "design": {"method": METHOD, **asdict(d.spec)},
        "loops": {lay.name: {**d.loops.loop_table(lay.level), **{k: num(v) for k, v in asdict(m).items()}}
                  for lay, m in zip(LEVELS, d.margins)},
    }


def write_design(path: str | Path, d: ClassicalDesign) -> Path:
    """Write the design TOML atomically."""
    return write_text_atomic(path, dumps_design(d))


def load_design(path: str | Path | None = None) -> ClassicalDesign:
    """A design file (default: the packaged design for the committed trim) with its margins."""
    data, source = read_design_toml(path)
    loops = loops_from_dict(data, source)
    try:
        design = S.table(Where(source), data, "design", required=False)
        spec = S.load_dataclass(DesignSpec, Where(source).at("design"),
                                {k: v for k, v in design.items() if k != "method"},
                                {f.name: S.Num(0.0) for f in fields(DesignSpec)})
        names = [f.name for f in fields(LoopMargins)]
        margins = tuple(LoopMargins(**{k: float(data["loops"][lay.name][k]) for k in names}) for lay in LEVELS)
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{source}: malformed classical design ({type(exc).__name__}: {exc})") from None
    return ClassicalDesign(loops, margins, spec, str(data.get("trim", "")), str(data.get("aircraft_digest", "")))
