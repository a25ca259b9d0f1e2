"""Shared fixtures: the hand-built linear model and one tiny paper run for the whole session.

Test modules do not import each other; what several of them need lives here.

- ``hand_model``: a hand-built, stable stand-in of the F-16 longitudinal model (a fresh
  :class:`LinearModel` per test: its arrays are writable). Variants with
  ``dataclasses.replace(hand_model, h_trim_m=...)``. ``hand_plant()``: a fresh linear plant on it.
- ``tiny_paper_settings`` / ``tiny_paper_run``: ``f16rl paper`` on a tiny configuration
  (FRL97711 and HRL, 2 runs per layer, 24000 samples, validated on the linear plant on task 3
  and held-out task 7, MCAP log), trained once per session and shared by test_paper.py and test_adapt.py. Tests
  read it, never write into its folder.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from f16rl.model import states as S
from f16rl.model.linear import LinearModel


#: digest of numpy's BLAS RK4 matrices (and a BLAS matrix-vector product) of the model that
#: tests/data/format-2.1.mcap carries, on the machine that wrote it (OpenBLAS's Haswell kernels;
#: SkylakeX and Zen give the same bits, Sandybridge and Prescott others). Logs before format 3.1
#: stepped the linear plant with those products, so they replay bit for bit only where they agree.
PRE_3_1_RECORDER_BLAS = "c92949a3bd2784c5"


def pre_3_1_blas_digest() -> str:
    import hashlib

    from f16rl.model.rk4 import blas_rk4_step
    from f16rl.recording import open_log
    from f16rl.recording.synthetic import model_from_extra

    log = open_log(Path(__file__).parent / "data" / "format-2.1.mcap")
    model = model_from_extra(dict(log.episode(2).context.extra)["linear_model"])
    phi, gam = blas_rk4_step(model.A, model.B)
    return hashlib.sha256(phi.tobytes() + gam.tobytes() + (phi @ gam[:, 1]).tobytes()).hexdigest()[:16]


@pytest.fixture(scope="session")
def recorder_blas() -> bool:
    """Whether this CPU's BLAS gives the bits of the machine that wrote the pre-3.1 fixtures:
    there they must replay bit for bit; elsewhere to within rounding (:func:`close_replay`)."""
    return pre_3_1_blas_digest() == PRE_3_1_RECORDER_BLAS


def assert_replays(r, log, recorder_blas: bool) -> None:
    """A replay of a pre-3.1 log: bit for bit on the recorder's BLAS; elsewhere every
    mismatch is a series column differing by rounding only (states within 1e-9 of the log)."""
    if recorder_blas:
        assert r.ok, (r.episode, r.mismatches)
        return
    if r.mismatches:
        assert r.mismatches[-1].endswith("whose last bits are those of the CPU that wrote it (docs/testing.md)")
    assert all(m.startswith("series column ") or "RK4 matrices" in m for m in r.mismatches[:-1]), r.mismatches
    logged = log.episode(r.episode).series
    if logged is not None:
        for j, name in enumerate(S.STATE_NAMES):
            if name in logged:
                np.testing.assert_allclose(r.x[:-1, j], logged[name], rtol=1e-9, atol=1e-9)


def assert_same_trim_file(new: dict, old: dict) -> None:
    """A regenerated trim file (JSON dicts) is the committed one, as far as any CPU can promise.

    Everything but the eigenmodes and A bit for bit: the trim and the measured rows come from
    JSBSim and our own scalar finite differences, the same on every CPU. The augmented gamma_dot
    row of A is a vector-matrix product (BLAS): its last bit depends on the kernel the CPU gets
    (OPENBLAS_CORETYPE=Sandybridge here moves one entry by 1 ulp), so A is compared within 1e-12
    of its largest entry. The modes are LAPACK's eigenvalues of A, whose last digits depend on
    the BLAS kernel too: eigenvalues within 1e-9 of the largest one's magnitude; damping,
    frequency and period (derived from them) within 1e-9 relative, where the mode is not a pole
    at the origin (there a rounding-size eigenvalue makes the damping 0/0).
    """
    def without_a(d):
        return {k: ({**v, "A": None} if k == "linear_model" else v) for k, v in d.items() if k != "modes"}

    assert without_a(new) == without_a(old)
    a_new, a_old = np.array(new["linear_model"]["A"]), np.array(old["linear_model"]["A"])
    np.testing.assert_allclose(a_new, a_old, rtol=0, atol=1e-12 * np.max(np.abs(a_old)))
    assert [(m["mode"], m.get("paper")) for m in new["modes"]] == [(m["mode"], m.get("paper")) for m in old["modes"]]
    scale = max(abs(complex(m["eigenvalue_re"], m["eigenvalue_im"])) for m in old["modes"])
    for a, b in zip(new["modes"], old["modes"]):
        for k in ("eigenvalue_re", "eigenvalue_im"):
            assert a[k] == pytest.approx(b[k], rel=0.0, abs=1e-9 * scale), (b["mode"], k)
        if b["frequency_rad_s"] > 1e-6:
            for k in ("damping", "frequency_rad_s", "period_s"):
                assert a[k] == pytest.approx(b[k], rel=1e-9), (b["mode"], k)


def build_hand_model() -> LinearModel:
    """Short period (alpha, q), phugoid (V, gamma), elevator and thrust actuators; positive
    elevator pitches the nose down; gamma = theta - alpha and gamma_dot = q - alpha_dot
    augmented consistently, as a linearisation produces them."""
    A = np.zeros((9, 9))
    B = np.zeros((9, 2))
    V0, d = 152.4, math.pi / 180
    A[S.ALPHA, [S.ALPHA, S.Q, S.DELTA_E, S.V]] = [-1.0, 1.0, -0.1, -0.002]
    A[S.Q, [S.ALPHA, S.Q, S.DELTA_E]] = [-1.5, -1.2, -8.0]
    A[S.THETA, S.Q] = 1.0
    A[S.GAMMA] = A[S.THETA] - A[S.ALPHA]
    A[S.V, [S.V, S.GAMMA, S.T, S.ALPHA]] = [-0.015, -9.81 * d, 4.8e-4, -0.05]
    A[S.H, S.GAMMA] = V0 * d
    A[S.T, S.T], B[S.T, S.T_CMD] = -1.0, 1.0
    A[S.DELTA_E, S.DELTA_E], B[S.DELTA_E, S.DELTA_E_CMD] = -20.2, 20.2
    A[S.GAMMA_DOT] = A[S.Q] - A[S.ALPHA] @ A
    B[S.GAMMA_DOT] = B[S.Q] - A[S.ALPHA] @ B
    return LinearModel(A=A, B=B, h_trim_m=4572.0, V_trim_mps=V0, alpha_trim_deg=4.5, thrust_trim_lbf=2190.0,
                       elevator_trim_deg=-1.35, description="test double")


@pytest.fixture
def hand_model() -> LinearModel:
    return build_hand_model()


@pytest.fixture(scope="session")
def tiny_paper_settings():
    from f16rl.experiments.paper import protocol as paper

    return paper.PaperSettings(runs_per_layer=2, strategies=("frl97711", "hrl"),
                               max_samples={"frl97711": 24_000, "hrl": 24_000}, validation_plants=("linear",),
                               validation_tasks=(3,), name="paper-test", heldout_tasks=(7,))


@pytest.fixture(scope="session")
def tiny_paper_seed() -> int:
    return 7


@pytest.fixture(scope="session")
def tiny_paper_run(tmp_path_factory, tiny_paper_settings, tiny_paper_seed):
    from f16rl.experiments.paper import protocol as paper

    run = paper.prepare_run(tmp_path_factory.mktemp("paper"), seed=tiny_paper_seed, settings=tiny_paper_settings)
    return paper.execute(run, progress=False)


@pytest.fixture(scope="session")
def hand_plant():
    """A factory of fresh linear plants on the hand-built model: ``hand_plant(input_delay_steps=0)``
    (stateless, so session-scoped: module fixtures may use it too)."""
    from f16rl.plants import make_plant

    return lambda **kw: make_plant("linear", trim=build_hand_model(), **kw)


def _lower_policies(task: str, seed: int = 3) -> dict:
    """Deterministic non-trivial frozen lower policies for ``task`` (a proportional-looking
    table, perturbed): the lower_policies argument of build_problem / train."""
    rng = np.random.default_rng(seed)
    pols = {"q_delta_e": np.arange(25)[::-1].copy(), "gamma_q": np.arange(25)}
    for k in pols:
        pols[k] = np.clip(pols[k] + rng.integers(-2, 3, 25), 0, 24)
    return {"q_delta_e": {}, "gamma_q": {"q_delta_e": pols["q_delta_e"]}, "h_gamma": pols, "flat": {}}[task]


@pytest.fixture(scope="session")
def lower_policies():
    """``lower_policies(task)``: the frozen lower layers of the trainer's bit-identity tests."""
    return _lower_policies


@pytest.fixture(scope="session")
def KernelArithmeticStepper():  # noqa: N802 - the fixture is a class
    """A PlantStepper that steps a problem's linear model in the kernels' arithmetic, for the
    plain-Python loop's plant branch (the JSBSim path): learning through it must equal the
    compiled path bit for bit."""
    from f16rl.learning.plain_loop import PlantStepper, _envelope

    class Stepper(PlantStepper):
        def __init__(self, p):
            self.phi, self.gam, self.pp = p.plant.phi.tolist(), p.plant.gam.tolist(), p.plant.par.tolist()
            self.x = [0.0] * 9

        def reset(self):
            self.x = [0.0] * 9
            return list(self.x)

        def __call__(self, u0, cmd):
            xn = []
            for i in range(9):
                acc = 0.0
                for j in range(9):
                    acc += self.phi[i][j] * self.x[j]
                acc += self.gam[i][0] * u0
                acc += self.gam[i][1] * cmd
                xn.append(acc)
            self.x = xn
            return list(xn), _envelope(xn, self.pp)

    return Stepper


# --- the fast subset: ``python -m pytest -m fast`` (docs/testing.md) ----------------------------
#: whole test modules (their tests not marked ``slow``) and single tests (``module::test``: every
#: parametrisation) of the fast subset, chosen by their measured durations (``pytest --durations=0``):
#: a cross-section of every package that runs in well under a minute once numba's cache is warm.
#: No test here may use ``tiny_paper_run`` (a session-long training). tests/test_fast_subset.py
#: checks that every entry still names a test.
FAST = (
    # model, discretisation, linearisation
    "test_model_forms.py", "test_discretise.py", "test_linearise.py",
    # plants, the aircraft, the committed trim and the layout
    "test_linear_plant.py", "test_jsbsim_plant.py", "test_stevens_lewis.py", "test_aircraft.py", "test_packaging.py",
    "test_trim.py::test_default_trim_values", "test_trim.py::test_the_default_is_the_packaged_file",
    "test_golden.py::test_inputs_are_the_ones_the_digests_were_made_from",
    "test_compare.py::test_small_doublet_linear_matches_jsbsim",
    # learning: the kernels, agents, the learner, the trainer's bit-identity with the reference
    "test_kernels.py", "test_plain_agents.py", "test_learner.py", "test_hybrid.py",
    "test_trainer.py::test_kernel_matches_python_reference_bit_for_bit",
    "test_trainer.py::test_same_seed_same_result_and_other_seed_differs",
    "test_stepped.py::test_compiled_episodes_are_the_plain_python_episodes_bit_for_bit",
    "test_controller.py::test_flat_controller",
    "test_classical.py::test_controller_commands_are_the_law_step_by_step",
    "test_classical.py::test_packaged_design_is_the_design_of_the_committed_trim",
    "test_pendulum.py::test_known_answers", "test_pendulum.py::test_compiled_dynamics_equal_pendulum_v1_step_for_step",
    # tasks and scoring
    "test_envs.py", "test_signals.py", "test_hierarchy.py",
    "test_flights.py::test_validation_scores_and_stand_in_beats_zero_action",
    # recording and replay
    "test_recording_compat.py", "test_recover_damage.py", "test_replay.py",
    "test_recording.py::test_every_record_kind_reads_back_with_the_plain_mcap_reader",
    "test_recording.py::test_own_reader_matches_and_batches_keep_per_episode_lookup",
    "test_recording.py::test_bad_files_give_one_line_log_errors",
    "test_recording.py::test_trainer_episodes_are_all_logged_and_replay_bitwise[q_delta_e-hrl-24000-False]",
    # the command line
    "test_cli_robustness.py", "test_cli_logs.py",
)


def _fast_key(item) -> tuple[str, str, str]:
    module = item.nodeid.split("::", 1)[0].rsplit("/", 1)[-1]
    name = item.nodeid.split("::", 1)[-1]
    return module, f"{module}::{name.split('[', 1)[0]}", f"{module}::{name}"


def pytest_collection_modifyitems(config, items):
    fast = set(FAST)
    for item in items:
        if item.get_closest_marker("slow") is None and fast.intersection(_fast_key(item)):
            item.add_marker(pytest.mark.fast)


@pytest.fixture(scope="session")
def pendulum_log(tmp_path_factory) -> Path:
    """A tiny `f16rl pendulum --quick` (12 test seeds, a hundredth of the episodes): its run.mcap."""
    from f16rl.cli import main
    from f16rl.experiments.pendulum.config import config_text

    out = tmp_path_factory.mktemp("pendulum")
    cfg = out / "tiny.toml"
    cfg.write_text(config_text().replace("test_size = 200", "test_size = 12")
                   .replace("train_size = 2000", "train_size = 40")
                   .replace("quick_episode_fraction = 0.2", "quick_episode_fraction = 0.01"))
    assert main(["pendulum", "--quick", "--config", str(cfg), "--out", str(out / "logs"), "--no-figures",
                 "--no-progress"]) == 0
    (path,) = out.glob("logs/*/run.mcap")
    return path
