"""The linear model in the forms a python-control user expects.

The paper's 9-state model (:class:`f16rl.model.linear.LinearModel`) carries gamma and
gamma_dot as states although they are exact combinations of the others
(``gamma = theta - alpha``, ``gamma_dot = q - alpha_dot``): its A has two zero eigenvalues
that no input reaches, so ``control.lqr`` on it fails ("Failed to find a finite
solution"). This module gives

* :func:`full`: the 9-state model itself, y = x;
* :func:`minimal`: the minimal 7-state realisation, states ``h, theta, V, alpha, q, T,
  delta_e`` (:data:`MINIMAL_STATES`), outputs the 9 paper states in the paper's order
  (:data:`OUTPUTS`, gamma and gamma_dot as output rows): from a consistent initial state
  (trim is one) its outputs are the 9-state model's states;
* :func:`discrete`: the plant's 100 Hz RK4 step (``LinearModel.rk4``) as a discrete system
  ``control.ss(phi, gam, C, D, dt=0.01)``, of either realisation.

Signal names are plain (``q``, ``delta_e_cmd``); units are in :data:`UNITS`
(= ``f16rl.model.states.UNITS``), never in the names:

=============  =====  ==========================================
signal         unit   kind
=============  =====  ==========================================
h              m      state, output
theta          deg    state, output
V              m/s    state, output
alpha          deg    state, output
q              deg/s  state, output
gamma          deg    output (state of the 9-state model only)
gamma_dot      deg/s  output (state of the 9-state model only)
T              lbf    state, output
delta_e        deg    state, output
T_cmd          lbf    input
delta_e_cmd    deg    input
=============  =====  ==========================================

Example::

    import control
    from f16rl.model.trimfile import load_trim
    sys = load_trim().linear_model.minimal()
    control.damp(sys)
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from f16rl.errors import ConfigError
from f16rl.model import states
from f16rl.model.rk4 import rk4_step

if TYPE_CHECKING:  # forms adapts a LinearModel; linear.py calls forms (its .statespace() ...)
    from f16rl.model.linear import LinearModel

#: states of the minimal realisation (the 9 paper states without gamma and gamma_dot)
MINIMAL_STATES: tuple[str, ...] = ("h", "theta", "V", "alpha", "q", "T", "delta_e")
#: index of each minimal state in the 9-state vector
MINIMAL_INDEX: tuple[int, ...] = tuple(states.STATE_NAMES.index(n) for n in MINIMAL_STATES)
#: outputs of every form: the 9 paper states, in the paper's order
OUTPUTS: tuple[str, ...] = states.STATE_NAMES
INPUTS: tuple[str, ...] = states.INPUT_NAMES
#: unit of every signal name
UNITS: dict[str, str] = states.UNITS

#: relative tolerance of the check that gamma and gamma_dot are the augmented rows
_CONSISTENCY_RTOL = 1e-9


def reduction(model: LinearModel) -> np.ndarray:
    """The 9x7 map ``x9 = T x7`` from the minimal states to the 9 paper states.

    Identity on the 7 minimal states, ``gamma = theta - alpha`` and
    ``gamma_dot = q - alpha_dot = q - A[alpha] x``. ConfigError if the model is not of that
    form: gamma_dot must feed nothing, alpha_dot must not depend on the inputs, and the
    9-state gamma and gamma_dot rows must be the derivatives of these combinations. A check of
    a user's numbers (a trim file's A and B): computed under np.errstate, so huge entries give
    the one-line ConfigError, not numpy RuntimeWarnings before it.
    """
    with np.errstate(all="ignore"):
        return _reduction(model)


def _reduction(model: LinearModel) -> np.ndarray:
    A, B = model.A, model.B
    scale = max(float(np.abs(A).max()), float(np.abs(B).max()), 1.0)
    tol = _CONSISTENCY_RTOL * scale
    if np.abs(A[:, states.GAMMA_DOT]).max() > tol:
        raise ConfigError("linear model: gamma_dot feeds other states; no minimal 7-state realisation")
    if np.abs(B[states.ALPHA]).max() > tol:
        raise ConfigError("linear model: alpha_dot depends on the inputs; gamma_dot is not a state combination")
    T = np.zeros((states.N_STATES, len(MINIMAL_STATES)))
    for j, i in enumerate(MINIMAL_INDEX):
        T[i, j] = 1.0
    T[states.GAMMA] = T[states.THETA] - T[states.ALPHA]
    # alpha_dot = A[alpha] x9 with x9 = T x7 (gamma_dot's column of A is zero)
    T[states.GAMMA_DOT] = T[states.Q] - A[states.ALPHA] @ T
    A7 = A[list(MINIMAL_INDEX)] @ T
    # the 9-state model must be the augmentation: d/dt (T x7) = A9 T x7 + B9 u = T (A7 x7 + B7 u)
    B7 = B[list(MINIMAL_INDEX)]
    # (written "not <=": an overflow to inf - inf is NaN, which no "> tol" would refuse)
    if not (np.abs(A @ T - T @ A7).max() <= tol and np.abs(B - T @ B7).max() <= tol):
        raise ConfigError(
            "linear model: the gamma/gamma_dot rows are not theta - alpha and q - alpha_dot of the other states"
        )
    return T


def minimal_matrices(model: LinearModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A7, B7, C, D) of the minimal realisation; C = :func:`reduction`, D = 0."""
    T = reduction(model)
    idx = list(MINIMAL_INDEX)
    A7 = model.A[idx] @ T
    B7 = model.B[idx].copy()
    return A7, B7, T, np.zeros((states.N_STATES, states.N_INPUTS))


def full(model: LinearModel, name: str = "f16_longitudinal"):
    """The paper's 9-state model as a continuous python-control StateSpace, y = x."""
    import control

    n = states.N_STATES
    return control.ss(model.A, model.B, np.eye(n), np.zeros((n, states.N_INPUTS)),
                      states=list(states.STATE_NAMES), inputs=list(INPUTS), outputs=list(OUTPUTS), name=name)


def minimal(model: LinearModel, name: str = "f16_longitudinal_7"):
    """The minimal 7-state realisation (continuous), outputs the 9 paper states."""
    import control

    A7, B7, C, D = minimal_matrices(model)
    return control.ss(A7, B7, C, D, states=list(MINIMAL_STATES), inputs=list(INPUTS),
                      outputs=list(OUTPUTS), name=name)


def discrete(model: LinearModel, dt_s: float = states.DT_S, *, minimal: bool = True, name: str | None = None):
    """The plant's RK4 step as a discrete StateSpace with ``dt = dt_s``.

    ``minimal=False``: the 9-state ``(phi, gam) = model.rk4(dt_s)``, y = x; stepping
    ``x+ = A x + B u`` with its matrices, summed in index order, is operation for operation the
    linear plant's step (``make_plant("linear")`` with no input delay; plants.linear.ordered_step).
    ``minimal=True``: the RK4 step of the 7-state realisation with C = :func:`reduction` (equal
    to the 9-state step to round-off, since RK4 is a polynomial in A and ``A9 T = T A7``).
    """
    import control

    n = states.N_STATES
    if minimal:
        A7, B7, C, D = minimal_matrices(model)
        phi, gam = rk4_step(A7, B7, dt_s)
        labels = list(MINIMAL_STATES)
    else:
        phi, gam = model.rk4(dt_s)
        C, D = np.eye(n), np.zeros((n, states.N_INPUTS))
        labels = list(states.STATE_NAMES)
    if name is None:
        name = f"f16_longitudinal_{'7' if minimal else '9'}_rk4"
    return control.ss(phi, gam, C, D, dt=dt_s, states=labels, inputs=list(INPUTS), outputs=list(OUTPUTS),
                      name=name)
