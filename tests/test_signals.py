"""Training and evaluation reference signals (Fig. 7-8)."""

from __future__ import annotations

import numpy as np
import pytest

from f16rl.learning import signals


def test_training_steps_held_twice_the_timescale_within_domain():
    rng = np.random.default_rng(0)
    hold = signals.hold_steps(1.05)
    assert hold == 210
    amps = signals.training_amplitudes(rng, 10.0, 2000, hold)
    ref = signals.training_reference(amps, 2000, hold)
    assert ref.size == 2001 and np.all(np.abs(ref) <= 10.0)
    changes = np.flatnonzero(np.diff(ref)) + 1
    assert list(changes) == list(range(hold, 2001, hold))
    many = signals.training_amplitudes(np.random.default_rng(1), 250.0, 10**6, 1)
    assert many.min() < -240 and many.max() > 240  # uses the whole domain


@pytest.mark.parametrize("timescale,seconds", [(1.05, 10.5), (9.41, 94.1), (17.77, 177.7)])
def test_evaluation_lengths_are_ten_timescales(timescale, seconds):
    for ref in signals.evaluation_set(1.0, timescale).values():
        assert ref.size - 1 == round(seconds / 0.01)


def test_evaluation_magnitudes():
    s = signals.evaluation_set(20.0, 9.41)
    assert np.max(np.abs(s["doublet"])) == 20.0 and np.max(s["ramp"]) == 20.0
    assert np.max(np.abs(s["3211"])) == 10.0
    assert np.max(np.abs(s["sine"])) == pytest.approx(10.0, rel=1e-3)  # half magnitude
    d = s["doublet"]
    assert d[0] == 0.0 and d.max() == 20.0 and d.min() == -20.0
    # 3211: pulse widths 3, 2, 1, 1 time units of the timescale
    widths = np.diff(np.flatnonzero(np.diff(s["3211"]) != 0))
    np.testing.assert_allclose(widths, [3 * 941, 2 * 941, 941, 941], atol=2)
    with pytest.raises(ValueError, match="allowed"):
        signals.unit_signal("square", np.zeros(3))
