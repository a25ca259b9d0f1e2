"""The paper's 9-state linear model as a plant: RK4 at 100 Hz (thesis section III).

``x[k+1] = Phi x[k] + Gam u[k - d]`` with ``Phi, Gam`` the exact RK4 step of
:meth:`f16rl.model.linear.LinearModel.rk4` and ``d`` the input delay in steps.

Input delay. JSBSim's ``run()`` integrates the equations of motion *before* its flight
controls and aerodynamics run, so a command set before step k first moves the states
after step k+1: one sample later than a plain discrete model (measured, see
``docs/jsbsim-f16.md``). The default here is the thesis's plain RK4 model
(``input_delay_steps=0``), which is exactly what the compiled training kernels step, so a
policy trained there flies identically on ``make_plant("linear")`` and its logs replay
bit for bit. ``input_delay_steps=1`` mimics JSBSim's timing; ``f16rl compare`` uses it so
that it compares responses, not a one-sample shift (peak q error for a 0.25 deg doublet:
2.8 % without, 0.6 % with the delay).

Elevator rate limit. JSBSim's pitch channel (and the thesis's aircraft's actuator) moves the
elevator at most 60 deg/s; the linear model's actuator row is a pure 20.2 rad/s lag, which asks
for 202 deg/s after a 10 deg step. ``elevator_rate_limit_deg_s=R`` (default 0: none, the
thesis's model) limits the elevator's move in a step to ``R dt``: where the lag would move it
further, the elevator command of that step is replaced by the one whose lag moves it exactly
``R dt`` (the actuator row of Phi, Gam), and the whole state steps with it. With the delay,
:func:`f16rl.plants.registry.actuator_preset` names the actuator of each aircraft ("jsbsim":
1 step and 60 deg/s; "stevens-lewis": 0 steps and 60 deg/s; "none").

Dynamics changes (:class:`f16rl.plants.base.Dynamics`):

- elevator effectiveness scales the effect of the elevator *position* state on every other
  state, i.e. column ``delta_e`` of A in all rows but ``delta_e`` itself (and the matching
  ``delta_e_cmd`` entries of B that the augmented gamma_dot row inherits from delta_e_dot).
  The actuator row is untouched: a weaker surface, not a slower actuator. Scaling whole
  columns keeps the augmented rows consistent (gamma = theta - alpha and
  gamma_dot = q - alpha_dot are linear in them).
- CG shift and mass change re-linearise the JSBSim aircraft through
  :func:`f16rl.aircraft.linear_model_for` (the only way to get them right on a linear
  model); a non-nominal CG or mass raises :class:`PlantError` where that is unavailable.

A reset re-trims: after ``reset(dynamics)`` the state is zero at the trim of the changed
aircraft (JSBSim's plant trims after its reset too). A mid-episode change keeps the state
but the old trim is no longer an equilibrium: see :class:`LinearPlant` for the constant
term that carries this. ``gamma_dot`` is ``q - alpha_dot`` and alpha_dot jumps with the
forces, so it is re-initialised from the new model to keep the state consistent.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numba as nb
import numpy as np

from f16rl.errors import PlantError
from f16rl.model import states
from f16rl.model.linear import LinearModel
from f16rl.model.rk4 import blas_rk4_step, ordered_product, rk4_step
from f16rl.plants.base import Dynamics, Limits, Plant, Termination

_DEG = math.pi / 180.0


@nb.njit(cache=True, fastmath=False)
def ordered_step(phi, gam, x, u0, u1, c_step):
    """``Phi x + Gam u (+ c_step)`` summed in index order, the compiled kernels' order
    (learning.kernels.plant_step), so this plant and the kernels fly the same bits; numpy's
    ``@`` would call a BLAS kernel whose last bits depend on the CPU (model.rk4)."""
    xn = np.empty(9)
    for i in range(9):
        acc = 0.0
        for j in range(9):
            acc += phi[i, j] * x[j]
        acc += gam[i, 0] * u0
        acc += gam[i, 1] * u1
        xn[i] = acc + c_step[i]
    return xn


@nb.njit(cache=True, fastmath=False)
def ordered_row(row, x):
    """``row @ x`` summed in index order (see :func:`ordered_step`)."""
    acc = 0.0
    for j in range(row.shape[0]):
        acc += row[j] * x[j]
    return acc


def scale_elevator_effectiveness(model: LinearModel, factor: float) -> LinearModel:
    """``model`` with the elevator position's effect on all other states scaled by ``factor``.

    Column ``delta_e`` of A and column ``delta_e_cmd`` of B, in every row but the actuator's:
    B's entries there come only from the augmented gamma_dot row (its derivative contains
    alpha_ddot, hence Z_de * delta_e_dot, hence the command), and they are elevator effect too.
    """
    rows = [i for i in range(states.N_STATES) if i != states.DELTA_E]
    A = model.A.copy()
    B = model.B.copy()
    A[rows, states.DELTA_E] *= factor
    B[rows, states.DELTA_E_CMD] *= factor
    # the same moment from a weaker surface needs a larger trim deflection (aero ~linear in it)
    return replace(
        model, A=A, B=B, elevator_trim_deg=model.elevator_trim_deg / factor,
        description=f"{model.description} (elevator x{factor:g})".strip(),
    )


def load_factor_g(x: np.ndarray, V_trim_mps: float, gamma_trim_deg: float = 0.0) -> float:
    """Normal load factor from the flight-path rate: ``nz = cos(gamma) + V gamma_dot / g``.

    Exact for the wind-axis normal force in the vertical plane (wings level); the thrust
    component along the normal is neglected (its share is small at the trim alpha).
    """
    gamma_rad = (gamma_trim_deg + float(x[states.GAMMA])) * _DEG
    V_mps = V_trim_mps + float(x[states.V])
    return math.cos(gamma_rad) + V_mps * float(x[states.GAMMA_DOT]) * _DEG / states.G0_MPS2


def termination_of(
    x: np.ndarray, model: LinearModel, limits: Limits, gamma_trim_deg: float = 0.0
) -> Termination:
    """Why the absolute state ``trim + x`` is outside ``limits`` (first reason in enum order).

    Runs every step, so it works on Python floats (a 9-element ``tolist`` and a handful of
    comparisons cost less than one numpy reduction).
    """
    h, _, v, alpha, _, gamma, gamma_dot, _, _ = xl = x.tolist()
    if not math.isfinite(math.fsum(xl)):  # any NaN or Inf makes the sum non-finite
        return Termination.NON_FINITE
    if model.h_trim_m + h < limits.h_min_m:
        return Termination.GROUND
    if not limits.alpha_min_deg <= model.alpha_trim_deg + alpha <= limits.alpha_max_deg:
        return Termination.ALPHA_LIMIT
    V_mps = model.V_trim_mps + v
    # nz = cos(gamma) + V gamma_dot / g, as in load_factor_g
    nz_g = math.cos((gamma_trim_deg + gamma) * _DEG) + V_mps * gamma_dot * _DEG / states.G0_MPS2
    if not limits.nz_min_g <= nz_g <= limits.nz_max_g:
        return Termination.LOAD_FACTOR
    if not limits.v_min_mps <= V_mps <= limits.v_max_mps:
        return Termination.SPEED
    return Termination.NONE


def trim_offset(reference: LinearModel, current: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """(x, u) of the ``reference`` trim as deviations from the ``current`` model's trim.

    Level flight at the same h and V: theta = alpha, gamma = gamma_dot = q = 0, and the
    engine and actuator in equilibrium (command = output).
    """
    dx = np.zeros(states.N_STATES)
    d_alpha = reference.alpha_trim_deg - current.alpha_trim_deg
    dx[states.THETA] = dx[states.ALPHA] = d_alpha
    dx[states.T] = reference.thrust_trim_lbf - current.thrust_trim_lbf
    dx[states.DELTA_E] = reference.elevator_trim_deg - current.elevator_trim_deg
    return dx, np.array([dx[states.T], dx[states.DELTA_E]])


class LinearPlant(Plant):
    """The 9-state linear model at one trim, RK4 at 100 Hz, with an optional input delay.

    ``model`` is the *nominal* model; dynamics changes derive the model in effect from it.
    ``relinearise(dynamics) -> LinearModel`` supplies models for CG/mass changes (default:
    :func:`f16rl.aircraft.linear_model_for` at the nominal trim condition, if present).
    Termination latches: the first reason is kept until :meth:`reset`.

    States are deviations from the *reference* trim: the trim of the dynamics in effect at
    the last reset (a reset re-trims, as JSBSim's does). A mid-episode change swaps in the
    model linearised at the new configuration's own trim; the reference trim is then no
    longer an equilibrium, which enters as a constant term ``c = A o_x + B o_u`` with
    ``(o_x, o_u)`` the reference trim seen from the new one. Example: halving the elevator
    effectiveness at trim halves the nose-up moment of the (negative) trim deflection, so
    the nose drops as it does on JSBSim, instead of the aircraft carrying on undisturbed.
    """

    name = "linear"

    def __init__(
        self,
        model: LinearModel,
        *,
        dynamics: Dynamics | None = None,
        limits: Limits | None = None,
        input_delay_steps: int = 0,
        elevator_rate_limit_deg_s: float = 0.0,
        relinearise=None,
        dt_s: float = states.DT_S,
    ) -> None:
        if int(input_delay_steps) != input_delay_steps or input_delay_steps < 0:
            raise PlantError(f"input_delay_steps must be an integer >= 0 (got {input_delay_steps})")
        rate = float(elevator_rate_limit_deg_s)
        if not (math.isfinite(rate) and rate >= 0.0):
            raise PlantError(f"elevator_rate_limit_deg_s must be >= 0 (0: none; got {elevator_rate_limit_deg_s})")
        self.elevator_rate_limit_deg_s = rate
        if not (np.all(np.isfinite(model.A)) and np.all(np.isfinite(model.B))):
            raise PlantError("linear model has non-finite A or B entries")
        self.nominal_model = model
        self.limits = limits or Limits()
        self.input_delay_steps = int(input_delay_steps)
        self.dt_s = float(dt_s)
        # the most the elevator may move in one step (None: no rate limit)
        self._de_step_max = rate * self.dt_s if rate > 0.0 else None
        self._relinearise = relinearise
        # level-flight trims have gamma = 0; a climbing trim would record its own
        self._gamma_trim_deg = float(model.meta.get("gamma_trim_deg", 0.0)) if model.meta else 0.0
        self._x = np.zeros(states.N_STATES)
        self._dynamics = Dynamics()
        self.reference_model = model
        self._blas = False
        self._set_model(model)
        self.reset(dynamics or Dynamics())

    # -- model in effect ---------------------------------------------------------------
    def use_blas_arithmetic(self) -> None:
        """Step with numpy's ``@`` (BLAS) as before log format 3.1, so that such logs replay
        (bit for bit only on a CPU whose BLAS kernel gives the recording machine's bits)."""
        self._blas = True
        self._set_model(self.model)

    def _set_model(self, model: LinearModel) -> None:
        self.model = model
        o_x, o_u = trim_offset(self.reference_model, model)
        if self._blas:
            self._phi, self._gam = blas_rk4_step(model.A, model.B, self.dt_s)
            self._c = model.A @ o_x + model.B @ o_u
        else:
            self._phi, self._gam = model.rk4(self.dt_s)
            # 0 when the reference trim is this model's; in index order like every product here
            self._c = ordered_product(model.A, o_x[:, None])[:, 0] + ordered_product(model.B, o_u[:, None])[:, 0]
        # the constant term enters the RK4 step like an input held over the step
        with_c = np.column_stack([self._c, np.zeros(states.N_STATES)])
        step = blas_rk4_step if self._blas else rk4_step
        self._c_step = step(model.A, with_c, self.dt_s)[1][:, 0]
        self._has_c = bool(np.any(self._c))

    def _model_for(self, dynamics: Dynamics) -> LinearModel:
        base = self.nominal_model
        if dynamics.cg_shift_in != 0.0 or dynamics.mass_change_lb != 0.0:
            base = self._relinearised(dynamics)
        if dynamics.elevator_effectiveness != 1.0:
            base = scale_elevator_effectiveness(base, dynamics.elevator_effectiveness)
        return base

    def _relinearised(self, dynamics: Dynamics) -> LinearModel:
        relinearise = self._relinearise or _default_relinearise(self.nominal_model)
        model = relinearise(replace(dynamics, elevator_effectiveness=1.0))
        if not isinstance(model, LinearModel):
            raise PlantError("re-linearisation for a CG/mass change did not return a LinearModel")
        return model

    # -- Plant interface ---------------------------------------------------------------
    def reset(self, dynamics: Dynamics | None = None) -> np.ndarray:
        if dynamics is not None and dynamics != self._dynamics:
            model = self._model_for(dynamics)  # may raise: then nothing has changed
            self._dynamics = dynamics
        else:
            model = self.model
        self.reference_model = model
        self._set_model(model)
        self._x = np.zeros(states.N_STATES)
        self._u_queue = deque(np.zeros(states.N_INPUTS) for _ in range(self.input_delay_steps))
        self._u_applied = np.zeros(states.N_INPUTS)
        self._termination = Termination.NONE
        return self._x.copy()

    def step(self, u: np.ndarray) -> np.ndarray:
        # a copy: the caller may reuse and mutate its action array while it waits in the queue
        u = np.array(u, dtype=np.float64)
        if u.shape != (states.N_INPUTS,):
            raise PlantError(f"action must be [T_cmd_lbf, delta_e_cmd_deg], got shape {u.shape}")
        if not -1e300 < u[0] + u[1] < 1e300:  # NaN fails the comparison too; as the jsbsim plant
            raise PlantError(f"non-finite action {u!r}")
        if self._u_queue:
            self._u_queue.append(u)
            u = self._u_queue.popleft()
        if self._de_step_max is not None:
            u = self._rate_limited(u)
        if self._blas:
            x = self._phi @ self._x + self._gam @ u
            if self._has_c:
                x += self._c_step
        else:
            x = ordered_step(self._phi, self._gam, self._x, u[0], u[1], self._c_step)
        self._x = x
        self._u_applied = u
        if self._termination is Termination.NONE:
            self._termination = termination_of(x, self.reference_model, self.limits, self._gamma_trim_deg)
        return x.copy()

    def _rate_limited(self, u: np.ndarray) -> np.ndarray:
        """``u`` with the elevator command replaced, where the step would move the elevator
        further than the rate limit allows, by the command whose lag moves it exactly that far
        (the actuator row of Phi, Gam: delta_e' = phi_ee delta_e + gam_e u1 + c_e)."""
        de = states.DELTA_E
        x = self._x
        free = (self._phi[de] @ x if self._blas else ordered_row(self._phi[de], x)) + self._gam[de, 0] * u[0]
        if self._has_c:
            free += self._c_step[de]
        move = free + self._gam[de, 1] * u[1] - x[de]
        lim = self._de_step_max
        if -lim <= move <= lim:
            return u
        u = u.copy()
        u[1] = (x[de] + math.copysign(lim, move) - free) / self._gam[de, 1]
        return u

    def set_dynamics(self, dynamics: Dynamics) -> None:
        if dynamics == self._dynamics:
            return
        self._set_model(self._model_for(dynamics))
        self._dynamics = dynamics
        # gamma_dot = q - alpha_dot, and alpha_dot jumps with the new model (and its c)
        x = self._x
        m = self.model
        if self._blas:
            alpha_dot = m.A[states.ALPHA] @ x + m.B[states.ALPHA] @ self._u_applied + self._c[states.ALPHA]
        else:
            alpha_dot = (ordered_row(m.A[states.ALPHA], x) + ordered_row(m.B[states.ALPHA], self._u_applied)
                         + self._c[states.ALPHA])
        x[states.GAMMA_DOT] = x[states.Q] - alpha_dot

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()

    @property
    def termination(self) -> Termination:
        return self._termination

    @property
    def dynamics(self) -> Dynamics:
        return self._dynamics


def _default_relinearise(nominal: LinearModel):
    """CG/mass re-linearisation through the JSBSim aircraft, at the nominal trim condition."""
    try:
        from f16rl.aircraft import linear_model_for  # type: ignore[attr-defined]
    except ImportError:
        linear_model_for = None
    if linear_model_for is None:
        def unavailable(dynamics: Dynamics) -> LinearModel:
            raise PlantError(
                "CG shift and mass change on the linear plant need re-linearisation "
                "(f16rl.aircraft.linear_model_for), which is not available"
            )
        return unavailable

    def relinearise(dynamics: Dynamics) -> LinearModel:
        # re-trimmed and re-linearised by JSBSim (cached per process by linear_model_for)
        return linear_model_for(dynamics, h_m=nominal.h_trim_m, V_mps=nominal.V_trim_mps)
    return relinearise


def make_linear_plant(*, trim=None, dynamics: Dynamics | None = None, **options) -> LinearPlant:
    """The registry's factory (f16rl.plants.registry): ``trim`` a LinearModel, a loaded trim,
    a trim file's path or None (the committed trim)."""
    from pathlib import Path

    if not isinstance(trim, LinearModel):
        if trim is None or isinstance(trim, (str, Path)):
            from f16rl.model.trimfile import load_trim

            trim = load_trim(trim)
        model = getattr(trim, "linear_model", None)
        if not isinstance(model, LinearModel):
            raise PlantError(f"trim {trim!r} carries no linear model")
        trim = model
    return LinearPlant(trim, dynamics=dynamics, **options)
