"""Reference signals: random training steps (Fig. 7) and the four evaluation signals (Fig. 8).

Training: a random amplitude, uniform in ``[-domain, +domain]``, held for twice the
task's time-scale, repeated until the episode is filled.

Evaluation: doublet, 3211, ramp and sine, each defined on a unit-amplitude, 10-unit time
axis and stretched by the time-scale (the paper's 10.5 s, 94.1 s and 177.7 s for the
1.05 s, 9.41 s and 17.77 s layers are ``10 * timescale``) and by the domain. The 3211
and the sine peak at half the domain. Exact shapes (the paper only shows Fig. 8), in
units of tau = t / timescale:

* doublet: +1 on [1, 3), -1 on [3, 5), 0 elsewhere
* 3211: +0.5 on [1, 4), -0.5 on [4, 6), +0.5 on [6, 7), -0.5 on [7, 8), 0 elsewhere
* ramp: 0 at tau = 0 rising linearly to 1 at tau = 10
* sine: 0.5 sin(2 pi tau / 5) (two periods)
"""

from __future__ import annotations

import numpy as np

from f16rl.model import states

EVAL_SIGNALS: tuple[str, ...] = ("doublet", "3211", "ramp", "sine")
EVAL_LENGTH_UNITS = 10.0


def hold_steps(timescale_s: float, dt_s: float = states.DT_S) -> int:
    """Steps each training amplitude is held: twice the time-scale."""
    return max(1, int(round(2.0 * timescale_s / dt_s)))


def training_amplitudes(rng: np.random.Generator, domain: float, n_steps: int, hold: int) -> np.ndarray:
    """Amplitudes of the step segments covering steps 0..n_steps (inclusive)."""
    n_seg = n_steps // hold + 1
    return rng.uniform(-domain, domain, n_seg)


def training_reference(amps: np.ndarray, n_steps: int, hold: int) -> np.ndarray:
    """The per-step training reference (length n_steps + 1) from its amplitudes."""
    return amps[np.arange(n_steps + 1) // hold]


def unit_signal(name: str, tau: np.ndarray) -> np.ndarray:
    """Unit-amplitude evaluation shape on tau in [0, 10]."""
    tau = np.asarray(tau, dtype=np.float64)
    if name == "doublet":
        return np.where((tau >= 1) & (tau < 3), 1.0, 0.0) - np.where((tau >= 3) & (tau < 5), 1.0, 0.0)
    if name == "3211":
        out = np.zeros_like(tau)
        for lo, hi, sign in ((1, 4, 1.0), (4, 6, -1.0), (6, 7, 1.0), (7, 8, -1.0)):
            out = np.where((tau >= lo) & (tau < hi), 0.5 * sign, out)
        return out
    if name == "ramp":
        return np.clip(tau / EVAL_LENGTH_UNITS, 0.0, 1.0)
    if name == "sine":
        return 0.5 * np.sin(2.0 * np.pi * tau / 5.0)
    raise ValueError(f"unknown evaluation signal {name!r}; allowed: {', '.join(EVAL_SIGNALS)}")


def evaluation_reference(name: str, domain: float, timescale_s: float, dt_s: float = states.DT_S) -> np.ndarray:
    """Per-step reference (length n_steps + 1) over ``10 * timescale_s`` seconds."""
    n_steps = int(round(EVAL_LENGTH_UNITS * timescale_s / dt_s))
    tau = np.arange(n_steps + 1) * dt_s / timescale_s
    return domain * unit_signal(name, tau)


def evaluation_set(domain: float, timescale_s: float) -> dict[str, np.ndarray]:
    return {n: evaluation_reference(n, domain, timescale_s) for n in EVAL_SIGNALS}
