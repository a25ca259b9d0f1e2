"""The plant's 100 Hz step of a linear system: classic RK4 as one fixed matrix step.

Its own module so that the python-control forms (:mod:`f16rl.model.forms`) and the linear model
(:mod:`f16rl.model.linear`) both use it without importing each other.

The matrices are formed with :func:`ordered_product`, sums in index order, not numpy's ``@``:
``@`` calls OpenBLAS, whose kernel (chosen per CPU: FMA or not, block order) decides the last
bits of Phi and Gam, and with them every later bit of a run. Elementwise products and sums are
IEEE-rounded the same on every CPU, so a seed gives the same run on any machine (or on a Dask
cluster of mixed CPUs). docs/testing.md lists what is bitwise and why.
"""

from __future__ import annotations

import numpy as np

from f16rl.model import states


def ordered_product(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``X @ Y`` with each entry summed in index order from 0.0: ``((0 + x0 y0) + x1 y1) + ...``.

    The same bits on every CPU (no BLAS kernel, no fused multiply-add); for the small matrices
    of a model (9 x 9) it costs microseconds.
    """
    X = np.asarray(X, dtype=np.float64)
    Y = np.asarray(Y, dtype=np.float64)
    if X.ndim != 2 or Y.ndim != 2 or X.shape[1] != Y.shape[0]:
        raise ValueError(f"ordered_product needs (n, k) and (k, m) matrices, got {X.shape} and {Y.shape}")
    Z = np.zeros((X.shape[0], Y.shape[1]))
    for k in range(X.shape[1]):
        Z = Z + X[:, k:k + 1] * Y[k:k + 1, :]
    return Z


def rk4_step(A: np.ndarray, B: np.ndarray, dt_s: float = states.DT_S) -> tuple[np.ndarray, np.ndarray]:
    """Exact one-step RK4 of ``x_dot = A x + B u`` with u held over the step.

    For a linear system classic RK4 is one fixed matrix step ``x+ = Phi x + Gam u`` with the
    Taylor polynomial of exp(hA) to 4th order (any state dimension); the products in index
    order (:func:`ordered_product`), so Phi and Gam are the same bits on every CPU.
    """
    h = dt_s
    eye = np.eye(A.shape[0])
    hA = h * np.asarray(A, dtype=np.float64)
    hA2 = ordered_product(hA, hA)
    hA3 = ordered_product(hA2, hA)
    phi = eye + hA + hA2 / 2.0 + hA3 / 6.0 + ordered_product(hA3, hA) / 24.0
    gam = ordered_product(h * eye + h * hA / 2.0 + h * hA2 / 6.0 + h * hA3 / 24.0, B)
    return phi, gam


def blas_rk4_step(A: np.ndarray, B: np.ndarray, dt_s: float = states.DT_S) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rk4_step` with numpy's ``@``: the arithmetic of logs before format 3.1.

    Kept only so that those logs replay; their last bits are those of the BLAS kernel of the CPU
    that made them, so they replay bit for bit only where this CPU's kernel gives the same bits.
    """
    h = dt_s
    eye = np.eye(A.shape[0])
    hA = h * A
    hA2 = hA @ hA
    hA3 = hA2 @ hA
    phi = eye + hA + hA2 / 2.0 + hA3 / 6.0 + hA3 @ hA / 24.0
    gam = (h * eye + h * hA / 2.0 + h * hA2 / 6.0 + h * hA3 / 24.0) @ B
    return phi, gam
