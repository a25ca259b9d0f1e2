"""Compiled helpers agree with their Python counterparts (discretiser, plant, envelope)."""

from __future__ import annotations

import numpy as np
import pytest

from f16rl.learning import kernels as K
from f16rl.learning.discretise import Discretiser
from f16rl.plants.base import Limits


def test_bin_index_matches_discretiser():
    d = Discretiser(25, 10.0, 0.8)
    xs = np.concatenate([np.linspace(-15, 15, 997), d.edges, [np.nan, np.inf, -np.inf]])
    got = [K.bin_index(x, d.edges, d.edges.size) for x in xs]
    assert got == [d.index(x) for x in xs]


def test_plant_step_is_rk4_matvec(hand_model):
    m = hand_model
    phi, gam = m.rk4()
    x = np.random.default_rng(0).normal(size=9)
    xn = np.zeros(9)
    K.plant_step(x, xn, phi, gam, 30.0, -2.0)
    np.testing.assert_allclose(xn, phi @ x + gam @ np.array([30.0, -2.0]), rtol=1e-13)


def test_envelope_matches_linear_plant_termination(hand_model):
    from f16rl.learning.problem import plant_par
    from f16rl.plants.linear import termination_of

    m = hand_model
    lim = Limits()
    pp = plant_par(m, lim)
    rng = np.random.default_rng(4)
    seen = set()
    for _ in range(3000):
        x = rng.normal(size=9) * np.array([3000, 5, 100, 30, 10, 10, 60, 1, 1])
        if rng.random() < 0.01:
            x[rng.integers(9)] = np.nan
        code = K.envelope(x, pp)
        assert code == int(termination_of(x, m, lim))
        seen.add(code)
    assert seen == {0, 1, 2, 3, 4, 5}


@pytest.mark.parametrize("v", [0.0, 10.0, 5e5, 9.99e5, 1e6, 1e9])
def test_schedule_matches_reference(v):
    from f16rl.learning.plain_agents import schedule

    assert K.schedule(1.0, 0.0, v, 0.001) == schedule(1.0, 0.0, v, 0.001)


def test_in_kernel_random_stream_matches_numpy_mirror():
    from f16rl.learning.problem import _episode_key_np, _uniforms_np, run_key

    base = run_key(7)
    for ep in (0, 1, 12345):
        key = _episode_key_np(base, ep)
        assert K.episode_key(base, ep) == int(key)
        # a key above 2**63 passed as a Python int must still use uint64 arithmetic
        counters = np.array([0, 1, 2, 999, K.AMP_COUNTER, K.AMP_COUNTER + 7], dtype=np.uint64)
        want = _uniforms_np(key, counters)
        got = [K.uniform(np.uint64(key), int(c)) for c in counters]
        assert got == want.tolist()
    assert int(_episode_key_np(base, 3)) != int(_episode_key_np(base, 4))


@pytest.mark.parametrize("discount", [0.99, 0.95, 1.0, 0.0])
def test_crash_value_matches_reference_bit_for_bit(discount):
    from f16rl.learning.plain_agents import crash_value

    for remaining in (-1, 0, 1, 2, 17, 1999, 6000, 17770):
        assert K.crash_value(250.0, discount, remaining) == crash_value(250.0, discount, remaining)
