"""The paper's 9-state linear longitudinal model (Eq. 6-8) as a value object.

``x_dot = A x + B u`` with x and u deviations from trim in the units of
:mod:`f16rl.model.states`. The model also carries the absolute trim values that the
flight-envelope checks need, so a plant or a compiled kernel can be built from it alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from f16rl.model import states


@dataclass(frozen=True)
class LinearModel:
    A: np.ndarray  # (9, 9), 1/s in the state units of f16rl.model.states
    B: np.ndarray  # (9, 2)
    h_trim_m: float
    V_trim_mps: float
    alpha_trim_deg: float
    thrust_trim_lbf: float = 0.0
    elevator_trim_deg: float = 0.0
    description: str = ""
    meta: dict = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        A = np.asarray(self.A, dtype=np.float64)
        B = np.asarray(self.B, dtype=np.float64)
        if A.shape != (states.N_STATES, states.N_STATES) or B.shape != (states.N_STATES, states.N_INPUTS):
            raise ValueError(f"LinearModel needs A 9x9 and B 9x2, got {A.shape} and {B.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    def rk4(self, dt_s: float = states.DT_S) -> tuple[np.ndarray, np.ndarray]:
        """Exact one-step RK4 of the linear system with u held over the step.

        For ``x_dot = A x + B u`` classic RK4 is one fixed matrix step
        ``x+ = Phi x + Gam u`` with the Taylor polynomial of exp(hA) to 4th order.
        """
        h = dt_s
        A, B = self.A, self.B
        eye = np.eye(A.shape[0])
        hA = h * A
        hA2 = hA @ hA
        hA3 = hA2 @ hA
        phi = eye + hA + hA2 / 2.0 + hA3 / 6.0 + hA3 @ hA / 24.0
        gam = (h * eye + h * hA / 2.0 + h * hA2 / 6.0 + h * hA3 / 24.0) @ B
        return phi, gam

    def statespace(self):
        """The model as a python-control StateSpace with named states and inputs (y = x)."""
        import control

        names = [f"{n}[{u}]" for n, u in zip(states.STATE_NAMES, states.STATE_UNITS)]
        inputs = [f"{n}[{u}]" for n, u in zip(states.INPUT_NAMES, states.INPUT_UNITS)]
        return control.ss(
            self.A, self.B, np.eye(states.N_STATES), np.zeros((states.N_STATES, states.N_INPUTS)),
            states=names, inputs=inputs, outputs=names, name="f16_longitudinal",
        )
