"""The 9-state linearisation: structure, known values, and gamma/gamma_dot consistency."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from f16rl.aircraft.linearise import augment
from f16rl.model import states as S
from f16rl.model.trimfile import load_trim

pytestmark = pytest.mark.jsbsim


@pytest.fixture(scope="module")
def fresh():
    from f16rl.aircraft.operating import operating_point
    from f16rl.aircraft.trim import TrimCondition

    return operating_point(TrimCondition())


def test_committed_model_equals_fresh_linearisation(fresh):
    # JSBSim's finite differences bit for bit; the gamma_dot row is q - alpha_row @ [A, B], a BLAS
    # product whose last bits the CPU's kernel picks (docs/testing.md): to 8 ulp of its scale
    committed = load_trim().linear_model
    rest = [i for i in range(S.N_STATES) if i != S.GAMMA_DOT]
    for c, f in ((committed.A, fresh.linear_model.A), (committed.B, fresh.linear_model.B)):
        np.testing.assert_array_equal(c[rest], f[rest])
        scale = np.abs(c[S.GAMMA_DOT]).max()
        np.testing.assert_allclose(c[S.GAMMA_DOT], f[S.GAMMA_DOT], rtol=0, atol=8 * np.finfo(float).eps * scale)


def test_structure_inputs_only_drive_the_lags(fresh):
    A, B = fresh.linear_model.A, fresh.linear_model.B
    # u reaches the airframe only through the engine and elevator lags (and gamma_dot,
    # whose alpha_dot term sees the elevator rate)
    assert np.count_nonzero(B[[S.H, S.THETA, S.V, S.ALPHA, S.Q, S.GAMMA], :]) == 0
    assert B[S.DELTA_E, S.DELTA_E_CMD] == pytest.approx(20.2)
    assert A[S.DELTA_E, S.DELTA_E] == pytest.approx(-20.2)
    assert A[S.T, S.T] == pytest.approx(-1.0) and B[S.T, S.T_CMD] == pytest.approx(1.0)
    # gamma and gamma_dot are outputs of the others, never inputs to them
    assert np.all(A[:, [S.GAMMA, S.GAMMA_DOT]] == 0.0)
    assert np.linalg.matrix_rank(A) == 7
    np.testing.assert_allclose(A[S.GAMMA], A[S.THETA] - A[S.ALPHA])


def test_known_physics(fresh):
    A = fresh.linear_model.A
    # positive elevator pitches the nose down, more thrust accelerates, h_dot = V0 * gamma
    assert A[S.Q, S.DELTA_E] < -1.0
    assert 0.0 < A[S.V, S.T] < 0.01
    v0 = fresh.point.V_mps
    assert A[S.H, S.THETA] == pytest.approx(v0 * np.pi / 180.0, rel=1e-3)
    # short period and phugoid as measured on this F-16 (docs/jsbsim-f16.md)
    sp, ph = fresh.modes[0], fresh.modes[1]
    assert sp["mode"] == "short period" and ph["mode"] == "phugoid"
    assert sp["eigenvalue_re"] == pytest.approx(-0.690, abs=0.01)
    assert sp["eigenvalue_im"] == pytest.approx(0.656, abs=0.01)
    assert 0.06 < ph["eigenvalue_im"] < 0.09 and -0.02 < ph["eigenvalue_re"] < 0.0
    assert sp["paper"]["eigenvalue_re"] == -0.7621


def test_linear_trajectory_keeps_gamma_and_gamma_dot_consistent():
    model = load_trim().linear_model
    A, B = model.A, model.B

    def u_of(t):
        # elevator doublet plus a thrust step: excites both modes and both inputs
        de = 1.0 if 1.0 <= t < 2.0 else (-1.0 if 2.0 <= t < 3.0 else 0.0)
        return np.array([300.0 if t >= 4.0 else 0.0, de])

    sol = solve_ivp(lambda t, x: A @ x + B @ u_of(t), (0.0, 20.0), np.zeros(9), max_step=0.01,
                    rtol=1e-9, atol=1e-12, dense_output=True)
    t = np.linspace(0.0, 20.0, 2001)
    x = sol.sol(t)
    alpha_dot = A[S.ALPHA] @ x  # B[alpha] = 0
    assert np.max(np.abs(x[S.ALPHA])) > 0.1  # it did move
    np.testing.assert_allclose(x[S.GAMMA], x[S.THETA] - x[S.ALPHA], atol=1e-7)
    np.testing.assert_allclose(x[S.GAMMA_DOT], x[S.Q] - alpha_dot, atol=1e-7)
    # and with the paper's discrete RK4 at 100 Hz too
    phi, gam = model.rk4()
    xk = np.zeros(9)
    for k in range(2000):
        xk = phi @ xk + gam @ u_of(k * 0.01)
        assert abs(xk[S.GAMMA] - (xk[S.THETA] - xk[S.ALPHA])) < 1e-9
        assert abs(xk[S.GAMMA_DOT] - (xk[S.Q] - A[S.ALPHA] @ xk)) < 1e-9


def test_augment_is_pure_algebra():
    rng = np.random.default_rng(np.random.SeedSequence(7))
    A4 = rng.normal(size=(9, 9))
    A4[:, [S.GAMMA, S.GAMMA_DOT]] = 0.0
    A, B = augment(A4)
    np.testing.assert_array_equal(A[S.THETA], np.eye(9)[S.Q])
    np.testing.assert_allclose(A[S.GAMMA_DOT], A[S.Q] - A[S.ALPHA] @ A)
    np.testing.assert_allclose(B[S.GAMMA_DOT], B[S.Q] - A[S.ALPHA] @ B)


def test_statespace_has_named_states_and_units():
    ss = load_trim().linear_model.statespace()
    assert ss.state_labels[0] == "h" and ss.input_labels == ["T_cmd", "delta_e_cmd"]  # units: states.UNITS
