"""The compiled training kernels' plant step, replayed: kept in its own module so numba's
cache (keyed on this file) never goes stale when the rest of the recording code changes.

The arithmetic is the one of ``f16rl.learning.kernels.plant_step`` (index-order sums,
fastmath off, velocity hold ``-gain * V``), which is what makes replay bitwise."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, fastmath=False, nogil=True)
def replay_linear(phi, gam, vh_gain, velocity_hold, x0, de_cmd):
    """States x_0..x_n and inputs u_0..u_{n-1} for elevator commands ``de_cmd`` (n,)."""
    n = de_cmd.shape[0]
    xs = np.empty((n + 1, 9))
    us = np.empty((n, 2))
    x = x0.copy()
    xs[0] = x
    for t in range(n):
        u0 = -vh_gain * x[2] if velocity_hold else 0.0
        u1 = de_cmd[t]
        for i in range(9):
            acc = 0.0
            for j in range(9):
                acc += phi[i, j] * x[j]
            acc += gam[i, 0] * u0
            acc += gam[i, 1] * u1
            xs[t + 1, i] = acc
        for i in range(9):
            x[i] = xs[t + 1, i]
        us[t, 0] = u0
        us[t, 1] = u1
    return xs, us
