"""The JSBSim plant: reset to trim, determinism, settings after reset, dynamics, termination."""

import numpy as np
import pytest

from f16rl.errors import PlantError
from f16rl.model import states as S
from f16rl.plants.base import Dynamics, Limits, Termination

pytestmark = pytest.mark.jsbsim


@pytest.fixture(scope="module")
def plant():
    from f16rl.plants.jsbsim import JSBSimPlant

    return JSBSimPlant()


def _doublet(n=300):
    u = np.zeros((n, 2))
    u[50:100, S.DELTA_E_CMD] = 0.5
    u[100:150, S.DELTA_E_CMD] = -0.5
    u[120:, S.T_CMD] = 200.0
    return u


def _run(plant, u, dynamics=None):
    plant.reset(dynamics)
    return np.array([plant.step(a) for a in u])


def test_reset_is_trim_and_holds(plant):
    x0 = plant.reset()
    assert np.array_equal(x0, np.zeros(9))
    xs = _run(plant, np.zeros((200, 2)))
    assert np.max(np.abs(xs[:, [S.THETA, S.ALPHA, S.Q]])) < 0.01  # deg, deg/s
    assert plant.termination == Termination.NONE


def test_bitwise_deterministic_across_resets_and_instances(plant):
    from f16rl.plants.jsbsim import JSBSimPlant

    u = _doublet()
    a = _run(plant, u)
    b = _run(plant, u)
    c = _run(JSBSimPlant(), u)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.max(np.abs(a[:, S.Q])) > 0.2  # the doublet did something


def test_settings_reapplied_after_reset(plant):
    plant.reset(Dynamics(elevator_effectiveness=0.5, cg_shift_in=3.0, mass_change_lb=1000.0))
    _run(plant, np.zeros((10, 2)), None)
    fdm = plant.session.fdm
    # (propulsion/fuel_freeze is write-only in JSBSim: its effect is checked below)
    assert fdm["fcs/fbw-override"] == 1
    assert fdm["fcs/f16rl/elevator-effectiveness"] == 0.5
    assert fdm["inertia/weight-lbs"] == pytest.approx(20630.0 + 1000.0)
    assert fdm["inertia/cg-x-in"] == pytest.approx(plant.session.nominal_cg_x_in + 3.0, abs=1e-6)
    fuel = fdm["propulsion/total-fuel-lbs"]
    _run(plant, np.zeros((500, 2)), None)
    assert fdm["propulsion/total-fuel-lbs"] == fuel  # frozen again after the reset
    plant.reset(Dynamics())


def test_elevator_is_direct_and_effectiveness_scales_it(plant):
    u = np.zeros((100, 2))
    u[:, S.DELTA_E_CMD] = 1.0
    xs = _run(plant, u)
    # first-order lag 20.2 rad/s (discretised by JSBSim; one frame of run() ordering)
    assert xs[-1, S.DELTA_E] == pytest.approx(1.0, abs=1e-3)
    assert 0.1 < xs[3, S.DELTA_E] < 0.9
    fdm = plant.session.fdm
    assert np.degrees(fdm["fcs/elevator-pos-rad"]) == pytest.approx(plant.trim_point.elevator_deg + 1.0, abs=1e-3)
    plant.set_dynamics(Dynamics(elevator_effectiveness=0.5))
    plant.step(u[0])
    want = 0.5 * (plant.trim_point.elevator_deg + 1.0)
    assert np.degrees(fdm["fcs/elevator-pos-rad"]) == pytest.approx(want, abs=1e-3)
    assert plant.state[S.DELTA_E] == pytest.approx(1.0, abs=1e-3)  # reported: actuator output
    plant.reset(Dynamics())


def test_rate_limit_and_clip(plant):
    u = np.zeros((200, 2))
    u[:, S.DELTA_E_CMD] = 60.0  # beyond the +/-25 deg clip
    xs = _run(plant, u, None)
    rate = np.diff(xs[:, S.DELTA_E]) / S.DT_S
    assert np.max(rate) == pytest.approx(60.0, rel=1e-6)
    assert np.max(xs[:, S.DELTA_E] + plant.trim_point.elevator_deg) <= 25.0 + 1e-9


def test_thrust_lag_and_speed(plant):
    u = np.zeros((300, 2))
    u[:, S.T_CMD] = 1000.0
    xs = _run(plant, u)
    # T state: exact first-order lag, 1 s time constant
    assert xs[99, S.T] == pytest.approx(1000.0 * (1 - np.exp(-1.0)), rel=1e-9)
    assert xs[-1, S.V] > 0.5  # m/s: more thrust, faster
    assert plant.engine_thrust_lbf > plant.trim_point.thrust_lbf + 500.0


def test_reset_with_dynamics_retrims(plant):
    x0 = plant.reset(Dynamics(cg_shift_in=2.0))
    assert np.array_equal(x0, np.zeros(9))
    aft = plant.trim_point.elevator_deg
    plant.reset(Dynamics())
    assert aft != plant.trim_point.elevator_deg
    xs = _run(plant, np.zeros((100, 2)), Dynamics(cg_shift_in=2.0))
    assert np.max(np.abs(xs[:, S.Q])) < 0.01


def test_terminations():
    from f16rl.plants.jsbsim import JSBSimPlant

    p = JSBSimPlant(limits=Limits(alpha_max_deg=8.0))
    p.reset()
    for _ in range(300):
        p.step((0.0, -10.0))  # nose up hard
        if p.termination:
            break
    assert p.termination == Termination.ALPHA_LIMIT
    p = JSBSimPlant(limits=Limits(nz_max_g=2.0, alpha_max_deg=45.0))
    for _ in range(300):
        p.step((0.0, -10.0))
        if p.termination:
            break
    assert p.termination in (Termination.LOAD_FACTOR,)
    # ground: a trim 300 ft up, nose down
    from f16rl.aircraft.trim import TrimCondition

    p = JSBSimPlant(trim=TrimCondition(300.0, 500.0), limits=Limits(nz_min_g=-50.0, nz_max_g=50.0))
    for _ in range(3000):
        p.step((0.0, 1.0))
        if p.termination:
            break
    assert p.termination == Termination.GROUND
    with pytest.raises(PlantError):
        p.step((float("nan"), 0.0))


def test_velocity_hold_matches_base_law(plant):
    from f16rl.plants.base import velocity_hold_thrust_lbf

    plant.reset()
    for _ in range(50):
        plant.step((plant.velocity_hold_thrust_lbf(), 0.5))
    assert plant.velocity_hold_thrust_lbf() == velocity_hold_thrust_lbf(plant.state)
    v = plant.state[S.V]
    assert v != 0 and np.sign(plant.velocity_hold_thrust_lbf()) == -np.sign(v)  # slower -> more thrust


def test_returned_states_are_fresh_arrays(plant):
    plant.reset()
    a = plant.step((0.0, 1.0))
    kept = a.copy()
    b = plant.step((0.0, 1.0))
    assert not np.shares_memory(a, b) and np.array_equal(a, kept)  # callers may store them
    a[:] = 123.0
    b_state = plant.state
    b[:] = 456.0  # a caller modifying its array changes neither the plant nor other steps
    assert np.array_equal(plant.state, b_state) and not np.any(b_state == 456.0)
    assert plant.velocity_hold_thrust_lbf() == -S.VELOCITY_HOLD_GAIN_LBF_PER_MPS * b_state[S.V]


def test_skipped_writes_and_action_types_change_nothing(plant):
    # step() skips the throttle/elevator writes when they would write the same value, and
    # turns an ndarray action into floats: both must be bitwise invisible
    u = _doublet(250)
    u[200:, S.T_CMD] = 0.0  # held thrust (writes skipped), then a step up and back (lag moving)
    fast = _run(plant, u)
    plant.reset()
    forced = []
    for a in u:
        plant._throttle_for_lag = plant._de_cmd = float("nan")  # force every write
        forced.append(plant.step(tuple(float(v) for v in a)))
    assert np.array_equal(fast, np.array(forced))
    assert np.max(np.abs(fast[:, S.Q])) > 0.2
