"""The linear model in python-control's forms (f16rl.model.forms): 9-state, minimal 7-state, 100 Hz."""

from __future__ import annotations

import control
import numpy as np
import pytest

from f16rl.errors import ConfigError
from f16rl.model import forms, states as S
from f16rl.model.linear import LinearModel
from f16rl.model.trimfile import load_trim
from f16rl.plants import make_plant
from f16rl.plants.base import velocity_hold_thrust_lbf
from f16rl.plants.linear import ordered_step, scale_elevator_effectiveness


@pytest.fixture(scope="module")
def model() -> LinearModel:
    return load_trim().linear_model


def test_signal_names_are_plain_with_units_in_a_mapping(model):
    for sys in (model.statespace(), model.minimal(), model.discrete(), model.discrete(minimal=False)):
        assert sys.input_labels == ["T_cmd", "delta_e_cmd"]
        assert sys.output_labels == list(S.STATE_NAMES)
        assert all("[" not in n for n in sys.state_labels + sys.input_labels + sys.output_labels)
        assert all(n in forms.UNITS for n in sys.state_labels + sys.input_labels + sys.output_labels)
    assert model.minimal().state_labels == list(forms.MINIMAL_STATES)
    assert forms.UNITS["q"] == "deg/s" and forms.UNITS["delta_e_cmd"] == "deg" and forms.UNITS["h"] == "m"


def test_minimal_realisation_is_what_lqr_needs(model):
    # The 9-state model's deficiency as what it is, not as what one LAPACK build's solver does
    # with it (control.lqr raises on some OpenBLAS core types and returns a gain that does not
    # stabilise on others): gamma and gamma_dot add two poles at s = 0 that no input reaches, so
    # the PBH matrix [A - 0 I, B] has rank 7 of 9. The gap between the singular values is ~1e14,
    # far beyond rounding on any CPU.
    sv9 = np.linalg.svd(np.hstack([model.A, model.B]), compute_uv=False)
    assert sv9[6] > 1e-4 * sv9[0] and np.all(sv9[7:] < 1e-12 * sv9[0])
    sys7 = model.minimal()
    sv7 = np.linalg.svd(np.hstack([sys7.A, sys7.B]), compute_uv=False)
    assert sv7[-1] > 1e-4 * sv7[0]  # the minimal realisation has no uncontrollable pole at 0
    assert sys7.nstates == 7
    K, _, E = control.lqr(sys7, np.eye(7), np.eye(2))
    assert K.shape == (2, 7) and np.all(E.real < 0)
    # the 9-state model's poles are the minimal ones plus the two zero poles of gamma, gamma_dot
    p9 = np.sort_complex(np.linalg.eigvals(model.A))
    p7 = np.sort_complex(np.concatenate([np.linalg.eigvals(sys7.A), [0.0, 0.0]]))
    np.testing.assert_allclose(p9, p7, atol=1e-9)


@pytest.mark.parametrize("inp", [S.T_CMD, S.DELTA_E_CMD])
def test_minimal_outputs_reproduce_the_9_state_step_response(model, inp):
    t = np.arange(0.0, 20.0, 0.01)
    r9 = control.step_response(model.statespace(), T=t, input=inp)
    r7 = control.step_response(model.minimal(), T=t, input=inp)
    np.testing.assert_allclose(r7.outputs, r9.outputs, rtol=0.0, atol=1e-9)
    assert np.abs(np.asarray(r9.outputs)).max() > 0.5  # a response, not two zeros


def test_gamma_outputs_are_the_definitions(model):
    A7, B7, C, D = forms.minimal_matrices(model)
    x7 = np.random.default_rng(np.random.SeedSequence(3)).normal(size=7)
    y = C @ x7
    i = {n: forms.MINIMAL_STATES.index(n) for n in forms.MINIMAL_STATES}
    assert y[S.GAMMA] == pytest.approx(x7[i["theta"]] - x7[i["alpha"]])
    alpha_dot = A7[i["alpha"]] @ x7
    assert y[S.GAMMA_DOT] == pytest.approx(x7[i["q"]] - alpha_dot)
    assert not D.any()


def test_inconsistent_9_state_model_is_refused(model):
    A = model.A.copy()
    A[S.GAMMA, S.Q] += 0.5  # gamma no longer theta - alpha
    with pytest.raises(ConfigError, match="gamma"):
        forms.minimal(LinearModel(A=A, B=model.B, h_trim_m=1.0, V_trim_mps=1.0, alpha_trim_deg=0.0))


def _fly(plant, u_of, n):
    xs = [plant.state]
    for k in range(n):
        xs.append(plant.step(u_of(k, xs[-1])))
    return np.array(xs)


def _inputs(k, x):
    return np.array([velocity_hold_thrust_lbf(x), 0.5 * np.sin(0.02 * k) + (0.3 if 100 <= k < 200 else 0.0)])


@pytest.mark.parametrize("elevator", [1.0, 0.5])
def test_100hz_model_is_the_plants_rk4_step(model, elevator):
    m = scale_elevator_effectiveness(model, elevator) if elevator != 1.0 else model
    n = 1500
    ref = _fly(make_plant("linear", trim=m, input_delay_steps=0), _inputs, n)
    # 9-state form: the plant's own matrices and, summed in its index order, its arithmetic
    # bit for bit (numpy's @ would leave the last bits to the CPU's BLAS kernel)
    d9 = m.discrete(minimal=False)
    assert d9.dt == S.DT_S
    x = np.zeros(9)
    xs = [x]
    no_c = np.zeros(9)
    for k in range(n):
        u = _inputs(k, x)
        x = ordered_step(d9.A, d9.B, x, u[0], u[1], no_c)
        xs.append(x)
    np.testing.assert_array_equal(np.array(xs), ref)
    # 7-state form: its outputs are the plant's states to round-off
    d7 = m.discrete()
    z = np.zeros(7)
    ys = [d7.C @ z]
    for k in range(n):
        z = d7.A @ z + d7.B @ _inputs(k, ys[-1])
        ys.append(d7.C @ z)
    np.testing.assert_allclose(np.array(ys), ref, rtol=0.0, atol=1e-12 * max(1.0, np.abs(ref).max()))
    # and python-control's own simulation of the discrete system agrees
    u = np.array([_inputs(k, ref[k]) for k in range(n)]).T
    r = control.forced_response(d7, T=np.arange(n) * S.DT_S, U=u)
    np.testing.assert_allclose(r.outputs.T, ref[:n], rtol=0.0, atol=1e-12 * max(1.0, np.abs(ref).max()))


def test_readme_python_control_example_runs(capsys):
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme[readme.index("### python-control"):]
    code = section[section.index("```python") + len("```python"):]
    code = code[:code.index("```")]
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["K"].shape == (2, 7) and np.all(scope["poles"].real < 0) and scope["sys100"].dt == S.DT_S
    assert "deg/s" in capsys.readouterr().out
