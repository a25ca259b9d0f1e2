"""`f16rl adapt`: scenarios and changes, continuation from trained Q-tables, the study on a
tiny paper run (report, summary, figures, MCAP), mid-flight changes, CLI errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments.adapt import study as adapt
from f16rl.experiments.adapt.scenarios import Condition, get_scenario, load_scenarios
from f16rl.experiments.adapt.summary import CurvePoint, recovered_fraction, recovery_target, samples_to_reach
from f16rl.experiments.adapt.aircraft import Aircraft
from f16rl.experiments.paper.controllers import load_controller
from f16rl.experiments.adapt.online import OnlineLearner, make_layers
from f16rl.learning.learner import evaluator
from f16rl.model import states
from f16rl.plants.base import Dynamics
from f16rl.plants.linear import scale_elevator_effectiveness

@pytest.fixture(scope="module")
def tiny_run(tiny_paper_run) -> Path:
    """The folder of the session's tiny paper run (tests/conftest.py), with its HRL controller."""
    return tiny_paper_run.run_dir


@pytest.fixture(scope="module")
def trained(tiny_run):
    return load_controller(tiny_run, "hrl")


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scen.toml"
    p.write_text(text)
    return p


# -- scenarios ----------------------------------------------------------------------

def test_shipped_scenarios_parse_and_list(capsys):
    sc = load_scenarios()
    assert len(sc) >= 4
    assert {"elevator-half", "cg-aft", "heavy", "trim-20000ft-600fps", "to-jsbsim"} <= set(sc)
    assert main(["adapt", "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(sc)
    for line, s in zip(out, sc.values()):
        assert line.startswith(s.name) and s.description in line


def test_changes_compose_into_the_condition():
    base = Condition(plant="linear")
    assert get_scenario("elevator-half").apply(base).dynamics == Dynamics(elevator_effectiveness=0.5)
    assert get_scenario("cg-aft").apply(base).dynamics.cg_shift_in == 3.0
    t = get_scenario("trim-20000ft-600fps").apply(base)
    assert (t.altitude_ft, t.speed_fps, t.dynamics) == (20000.0, 600.0, Dynamics())
    assert get_scenario("to-jsbsim").apply(base).plant == "jsbsim"
    with pytest.raises(ConfigError, match="already flies"):
        get_scenario("to-jsbsim").apply(Condition(plant="jsbsim"))


@pytest.mark.parametrize("change, message", [
    ('{ change = "elevator_effectiveness", factor = 0.0 }',
     r"scen.toml: \[scenario\[0\].changes\[0\]\] factor: expected a number in \(0.0, 10.0\], got 0.0$"),
    ('{ change = "elevator_effectiveness", factor = -1.0 }', r"\] factor: expected a number in \(0.0, 10.0\]"),
    ('{ change = "elevator_effectiveness", factor = true }', r"\] factor: expected a number .*, got True"),
    ('{ change = "wing_loss", factor = 0.5 }', r"\] change: expected one of elevator_effectiveness, .*got 'wing_loss'"),
    ('{ change = "cg_shift", inch = 2.0 }', r"\] inch: unknown key; allowed: change, inches"),
    ('{ change = "mass_change", lb = 1e6 }', r"\] lb: expected a number in \[-5000.0, 10000.0\]"),
])
def test_bad_changes_are_config_errors(tmp_path, change, message):
    path = _write(tmp_path, f'[[scenario]]\nname = "x"\nchanges = [{change}]\n')
    with pytest.raises(ConfigError, match=message):
        load_scenarios(path)


def test_elevator_change_builds_the_scaled_linear_model():
    from f16rl.learning.config import default_config
    from f16rl.model.trimfile import load_trim

    aircraft = Aircraft(Condition(dynamics=Dynamics(elevator_effectiveness=0.5)), default_config(), "hrl")
    want = scale_elevator_effectiveness(load_trim().linear_model, 0.5)
    np.testing.assert_array_equal(aircraft.model.A, want.A)
    np.testing.assert_array_equal(aircraft.model.B, want.B)
    p = aircraft.problem("q_delta_e", {})
    np.testing.assert_array_equal(p.plant.phi, want.rk4(states.DT_S)[0])


# -- learning -----------------------------------------------------------------------

def test_continuation_starts_from_the_trained_policy_and_never_gets_worse(trained):
    layers = make_layers(trained, ("q_delta_e",), seed=1, stream="t")
    for task in trained.tasks:
        np.testing.assert_array_equal(layers[task].policy, trained.policy[task])
    aircraft = Aircraft(Condition(dynamics=Dynamics(elevator_effectiveness=0.5)), trained.config, "hrl")
    learner = OnlineLearner(trained.config, "hrl", layers, round_samples=24_000)
    p = aircraft.problem("q_delta_e", {})
    before = np.mean(evaluator(p).scores(layers["q_delta_e"].policy))
    learner.run(aircraft, 24_000)
    assert learner.samples >= 24_000
    assert not np.array_equal(layers["q_delta_e"].learner.q, trained.q["q_delta_e"])  # it learned
    assert np.mean(evaluator(p).scores(layers["q_delta_e"].policy)) >= before
    # frozen layers stayed as trained
    np.testing.assert_array_equal(layers["h_gamma"].policy, trained.policy["h_gamma"])
    evals = [e for e in learner.evaluations if e[1] == "q_delta_e"]
    assert len(evals) == 2  # every 12000 samples, as in training

    # same seed, same stream: the same tables
    again = make_layers(trained, ("q_delta_e",), seed=1, stream="t")
    OnlineLearner(trained.config, "hrl", again, round_samples=24_000).run(aircraft, 24_000)
    np.testing.assert_array_equal(again["q_delta_e"].learner.q, layers["q_delta_e"].learner.q)


def _assert_what_flies_never_gets_worse(learner, start, aircraft) -> None:
    """Each safe-rule decision compares with what flies (``start`` first), deploys exactly when the
    candidate is not worse on both judging sets, and what flies never gets worse on either."""
    flown = [start]
    for g in learner.gates:
        inc = ((g.incumbent_score, g.incumbent_completed), (g.incumbent_tasks, g.incumbent_tasks_completed))
        cand = ((g.candidate_score, g.candidate_completed), (g.candidate_tasks, g.candidate_tasks_completed))
        assert inc == flown[-1]
        assert g.deployed == all((c[1], c[0]) >= (i[1], i[0]) for c, i in zip(cand, inc))
        flown.append(cand if g.deployed else inc)
    for part in (0, 1):  # signals, tasks: never worse from one decision to the next
        seq = [(f[part][1], f[part][0]) for f in flown]
        assert seq == sorted(seq)
    assert learner.flying_evaluation(aircraft) == flown[-1]


def test_safe_rule_never_lets_the_flying_controller_get_worse(trained):
    """A layer policy that is good for its own layer can still wreck the controller; the safe
    rule keeps it off. Constructed: a q - delta_e table that holds full elevator everywhere."""
    from f16rl.experiments.adapt.online import controller_evaluation

    aircraft = Aircraft(Condition(dynamics=Dynamics(elevator_effectiveness=0.3)), trained.config, "hrl")
    wreck = np.zeros_like(trained.policy["q_delta_e"])  # action 0: the elevator's lower end, held
    flying = controller_evaluation(trained.config, "hrl", trained.policy, aircraft)
    wrecked = controller_evaluation(trained.config, "hrl", {**trained.policy, "q_delta_e": wreck}, aircraft)
    # the constructed candidate is worse for the whole controller on the altitude signals
    assert wrecked[0][0] < flying[0][0]
    # the tasks half of the evaluation is the six-task validation score of the controller
    v = aircraft.validate(trained.controller())
    assert flying[1] == (pytest.approx(v.mean_score, abs=1e-9), all(r.termination == 0 for r in v.results))

    safe = OnlineLearner(trained.config, "hrl", make_layers(trained, ("q_delta_e",), 1, "t"), 24_000)
    assert safe.offer("q_delta_e", wreck, aircraft) is False
    np.testing.assert_array_equal(safe.layers["q_delta_e"].policy, trained.policy["q_delta_e"])
    g = safe.gates[-1]
    assert (g.deployed, g.incumbent_score, g.candidate_score) == (False, flying[0][0], wrecked[0][0])
    assert safe.flying_evaluation(aircraft) == flying
    # without the rule the same offer flies (the behaviour before it)
    unsafe = OnlineLearner(trained.config, "hrl", make_layers(trained, ("q_delta_e",), 1, "t"), 24_000, safe=False)
    assert unsafe.offer("q_delta_e", wreck, aircraft) is True
    np.testing.assert_array_equal(unsafe.layers["q_delta_e"].policy, wreck)
    # a better candidate is taken: from the wreck back to the trained table
    safe.layers["q_delta_e"].policy = wreck.copy()
    assert safe.offer("q_delta_e", trained.policy["q_delta_e"], aircraft) is True
    assert safe.flying_evaluation(aircraft) == flying

    # online learning with every layer: each decision compares with what flies, and what flies
    # on the altitude signals never gets worse from one decision to the next
    learner = OnlineLearner(trained.config, "hrl", make_layers(trained, trained.tasks, 2, "t", restart=(0.5, 0.5)),
                            12_000)
    start = learner.flying_evaluation(aircraft)
    learner.run(aircraft, 144_000)
    assert len(learner.gates) >= 2, "the test needs decisions to check"
    _assert_what_flies_never_gets_worse(learner, start, aircraft)
    assert learner.exploration and all(c.episodes > 0 for c in learner.exploration.values())


def test_scenario_cost_is_read_from_its_measurement(tmp_path, capsys):
    from f16rl.classical import ClassicalController
    from f16rl.experiments.adapt import calibration as C

    path = _write(tmp_path, '[[scenario]]\nname = "weak"\ndescription = "weak elevator"\n'
                            'changes = [{ change = "elevator_effectiveness", factor = 0.2 }]\n')
    scenarios = load_scenarios(path)
    doc = C.measure_costs(scenarios, None)  # the classical cascade only: fast
    # the measurement is the cascade's own six-task scores before and after
    from f16rl.learning.config import default_config

    scores = []
    for cond in (Condition(), scenarios["weak"].apply(Condition())):
        a = Aircraft(cond, default_config(), "hrl")
        scores.append(a.validate(ClassicalController()).mean_score)
    assert doc["scenarios"]["weak"]["scores"]["classical"] == scores
    measured = C.cost_pct(*scores)
    assert measured < -10.0  # an elevator at 0.2 costs the cascade
    costs = tmp_path / "costs.json"
    C.write_costs(costs, doc)
    assert main(["adapt", "--list", "--scenarios", str(path), "--costs", str(costs)]) == 0
    assert f"classical {measured:+.0f} %" in capsys.readouterr().out
    # a different number in the file is what is listed: read, not computed or typed in
    doc["scenarios"]["weak"]["cost_pct"]["classical"] = -77.0
    C.write_costs(costs, doc)
    assert main(["adapt", "--list", "--scenarios", str(path), "--costs", str(costs)]) == 0
    assert "classical -77 %" in capsys.readouterr().out
    # a changed definition is not the one measured
    path.write_text(path.read_text().replace("0.2", "0.25"))
    assert main(["adapt", "--list", "--scenarios", str(path), "--costs", str(costs)]) == 0
    assert "not calibrated" in capsys.readouterr().out


def test_shipped_scenarios_are_calibrated_and_the_strong_ones_cost_every_controller():
    from f16rl.experiments.adapt import calibration as C

    doc = C.load_costs()
    for name in ("elevator-0.2", "trim-25000ft-450fps"):
        cost = C.scenario_cost(get_scenario(name), doc)
        assert cost is not None, f"{name}: run f16rl adapt --calibrate (module docstring)"
        assert set(cost) == {"classical", "hrl", "hrl_options"} and max(cost.values()) <= -10.0, (name, cost)


def test_change_at_step_hits_mid_flight():
    from f16rl.plants import make_plant
    from f16rl.plants.change import ChangeAtStep

    plant = make_plant("linear")
    proxy = ChangeAtStep(plant, Dynamics(elevator_effectiveness=0.5), at_step=50)
    u = np.array([0.0, -0.5])
    proxy.reset()
    xs = [proxy.step(u) for _ in range(100)]
    ref = make_plant("linear")
    ys = [ref.step(u) for _ in range(100)]
    np.testing.assert_array_equal(xs[49], ys[49])
    assert not np.allclose(xs[60], ys[60])
    assert plant.dynamics.elevator_effectiveness == 0.5
    proxy.reset()  # back to nominal for the next flight
    assert plant.dynamics == Dynamics()
    for _ in range(60):
        proxy.step(u)
    assert plant.dynamics.elevator_effectiveness == 0.5
    proxy.restore()  # after the last flight: the wrapped plant's next user gets it nominal
    assert plant.dynamics == Dynamics()


def test_recovery_metrics():
    pts = [CurvePoint(0, -40.0, (), ""), CurvePoint(10, -33.0, (), "q"),
           CurvePoint(20, -31.0, (), "g")]
    target = recovery_target(-30.0)
    assert target == pytest.approx(-31.5)
    assert samples_to_reach(pts, target) == 20
    assert samples_to_reach(pts, -20.0) is None
    assert recovered_fraction(-31.0, -30.0, -40.0) == pytest.approx(0.9)
    assert recovered_fraction(-25.0, -30.0, -20.0) == 1.0  # nothing lost


def test_gap_share_on_known_inputs():
    from f16rl.experiments.adapt.yardsticks import gap_share

    assert gap_share(-30.0, -40.0, -20.0) == pytest.approx(0.5)  # half the way from -40 to -20
    assert gap_share(-40.0, -40.0, -20.0) == 0.0
    assert gap_share(-15.0, -40.0, -20.0) == pytest.approx(1.25)  # better than the yardstick
    assert gap_share(-45.0, -40.0, -20.0) == pytest.approx(-0.25)  # worse than right after
    assert gap_share(-30.0, -40.0, -40.0) is None and gap_share(-30.0, -40.0, -50.0) is None  # no gap


def test_the_redesigned_cascade_is_designed_on_the_changed_model_and_flown_on_the_same_plant():
    from f16rl.classical import ClassicalController
    from f16rl.experiments.adapt.yardsticks import changed_model, fly_yardsticks, redesigned_cascade
    from f16rl.learning.config import default_config
    from f16rl.tasks.altitude_tasks import load_heldout_tasks

    cfg = default_config()
    nominal = Aircraft(Condition(), cfg, "hrl")
    weak = Aircraft(Condition(dynamics=Dynamics(elevator_effectiveness=0.2)), cfg, "hrl")
    assert changed_model(weak) is weak.model  # on the linear plant: the model the plant flies
    assert not np.array_equal(weak.model.A, nominal.model.A) or not np.array_equal(weak.model.B, nominal.model.B)
    re_nominal, note = redesigned_cascade(nominal, cfg)
    # (the packaged design was made by the same rules on the same model; LAPACK may move last digits)
    assert note == "" and np.allclose(re_nominal.loops.kp, ClassicalController().loops.kp, rtol=1e-4)
    re_weak, _ = redesigned_cascade(weak, cfg)
    assert not np.allclose(re_weak.loops.kp, re_nominal.loops.kp)  # new gains for the weak elevator
    fixed, redesigned = fly_yardsticks(weak, cfg, load_heldout_tasks())
    # the same tasks on the same plant: the yardsticks' scores are these flights'
    assert fixed.tuning == pytest.approx(weak.validate(ClassicalController()).mean_score, abs=0)
    assert redesigned.heldout == pytest.approx(weak.validate(re_weak, tasks=load_heldout_tasks()).mean_score, abs=0)
    assert redesigned.tuning > fixed.tuning  # the model-based answer wins back most of the loss
    for a in (nominal, weak):
        a.close()


# -- the study ----------------------------------------------------------------------

def test_study_writes_report_summary_figures_and_log(tiny_run, tmp_path):
    from f16rl.recording.reader import open_log

    out = tmp_path / "out"
    rc = main(["adapt", "--from", str(tiny_run), "--scenario", "elevator-half", "--max-samples", "60000",
               "--fresh-max-samples", "36000", "--round-samples", "24000", "--out", str(out)])
    assert rc == 0
    (run_dir,) = out.iterdir()
    s = json.loads((run_dir / "summary.json").read_text())
    assert s["after"]["elevator_effectiveness"] == 0.5 and s["before"]["elevator_effectiveness"] == 1.0
    assert s["curve"][0]["samples"] == 0 and s["curve"][0]["score"] == s["score_right_after"]
    assert s["curve"][-1]["samples"] == s["samples_online"] >= 60_000
    assert [p["layer"] for p in s["curve"][1:4]] == ["q_delta_e", "gamma_q", "h_gamma"]
    assert s["score_right_after"] != s["score_before"]  # the change matters to the controller
    assert s["recovery_target"] == pytest.approx(s["score_before"] - 0.05 * abs(s["score_before"]))
    if s["samples_to_recover"] is None:
        assert all(p["score"] < s["recovery_target"] for p in s["curve"])
    assert s["fresh_curve"] and s["fresh_curve"][0]["samples"] == 0
    # the fixed classical cascade flown before and after: the halved elevator costs it too
    assert s["classical_before"] != s["classical_after"]
    assert s["classical_before"] == pytest.approx(-8.65, abs=0.01)  # docs/classical.md, linear plant
    for f in s["figures"]:
        assert (run_dir / f).stat().st_size > 1000
    report = (run_dir / "report.md").read_text()
    assert "samples to get back within 5 %" in report and f"{s['score_before']:.2f}" in report
    # the yardsticks on the changed aircraft: fixed (= classical_after), re-designed, the fresh agent
    names = [y["name"] for y in s["yardsticks"]]
    assert names[:2] == ["fixed cascade", "re-designed cascade"] and names[2].startswith("fresh agent")
    assert s["yardsticks"][0]["tuning"] == s["classical_after"]
    assert s["yardsticks"][2]["tuning"] == s["fresh_curve"][-1]["score"]
    re_t = s["yardsticks"][1]["tuning"]
    if re_t > s["score_right_after"]:
        assert s["redesigned_gap_share"] == pytest.approx((s["score_final"] - s["score_right_after"])
                                                          / (re_t - s["score_right_after"]))
    assert "## Yardsticks on the changed aircraft" in report

    log = open_log(run_dir / "run.mcap")
    changes = [e for e in log.events if e["kind"] == "change"]
    assert len(changes) == 1
    assert changes[0]["after"]["elevator_effectiveness"] == 0.5
    assert changes[0]["at_samples"] == 0
    assert any(e["kind"] == "change_mid_flight" for e in log.events)
    training = [i for i in log.infos if i["kind"] == "training"]
    adapt_eps = [i for i in training if i["stage"].startswith("adapt/")]
    assert sum(i["extra"]["episode_samples"] for i in adapt_eps) == s["samples_online"]
    # the tiny run is poor: the fresh agent may meet the target before learning at all
    fresh_eps = [i for i in training if i["stage"].startswith("fresh/")]
    assert sum(i["extra"]["episode_samples"] for i in fresh_eps) == s["fresh_curve"][-1]["samples"]
    assert sum(1 for i in log.infos if i["kind"] == "validation") >= 6 * 3


def test_change_after_samples_learns_on_the_nominal_plant_first(trained, tmp_path):
    path = _write(tmp_path, '[[scenario]]\nname = "late"\nat_samples = 24000\n'
                            'changes = [{ change = "elevator_effectiveness", factor = 0.5 }]\n')
    sc = get_scenario("late", path)
    st = adapt.AdaptSettings(max_samples=24_000, fresh_max_samples=0, round_samples=24_000,
                             layers=("q_delta_e",))
    s = adapt.run_adaptation(trained, sc, st, tmp_path / "run")
    assert s.change_at_samples == 24_000
    assert s.samples_online == 24_000 and not s.fresh_curve


# -- CLI errors ---------------------------------------------------------------------

def _fails(capsys, argv, message):
    assert main(["adapt", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_cli_bad_input_exits_2_and_writes_nothing(tiny_run, tmp_path, capsys):
    out = tmp_path / "out"
    common = ["--out", str(out)]
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "nope", *common], "unknown scenario 'nope'")
    bad = _write(tmp_path, '[[scenario]]\nname = "x"\nchanges = [{ change = "elevator_effectiveness", '
                           'factor = 0.0 }]\n')
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "x", "--scenarios", str(bad), *common],
           "scen.toml: [scenario[0].changes[0]] factor: expected a number in (0.0, 10.0], got 0.0")
    unk = _write(tmp_path, '[[scenario]]\nname = "x"\nchanges = [{ change = "flaps", factor = 1.0 }]\n')
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "x", "--scenarios", str(unk), *common],
           "[scenario[0].changes[0]] change: expected one of elevator_effectiveness, cg_shift, mass_change, trim, "
           "plant, got 'flaps'")
    empty = tmp_path / "empty"
    empty.mkdir()
    _fails(capsys, ["--from", str(empty), "--scenario", "elevator-half", *common], "is not a paper run folder")
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "elevator-half", "--controller", "frl25", *common],
           "has no trained frl25 controller")
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "elevator-half", "--layers", "wings", *common],
           "argument --layers: unknown wings")
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "elevator-half", "--layers", "flat", *common],
           "--layers for hrl")  # a layer name, not one of this controller's
    _fails(capsys, ["--from", str(tiny_run), "--scenario", "to-jsbsim", "--plant", "jsbsim", *common],
           "already flies")
    assert not out.exists()


@pytest.mark.parametrize("order", ["top-down", "coupled"])
def test_layer_orders_and_the_coupled_rule_never_deploy_a_worse_controller(trained, order):
    """top-down: the turns from the top layer down; coupled: a round of every layer's turn, each
    over the round's lower candidates, judged once for the whole hierarchy. Either way what
    flies never gets worse on the judging signals and tasks."""
    aircraft = Aircraft(Condition(dynamics=Dynamics(elevator_effectiveness=0.3)), trained.config, "hrl")
    learner = OnlineLearner(trained.config, "hrl", make_layers(trained, trained.tasks, 2, "t", restart=(0.5, 0.5)),
                            12_000, order=order)
    turns = []
    start = learner.flying_evaluation(aircraft)
    learner.run(aircraft, 144_000, on_turn=lambda t: turns.append(t) and False)
    if order == "top-down":
        assert turns[:3] == ["h_gamma", "gamma_q", "q_delta_e"]
        assert all("+" not in g.layer for g in learner.gates)
    else:
        assert turns[:3] == ["q_delta_e", "gamma_q", "h_gamma"]
        # one decision per round, naming every layer whose candidate changed
        assert 1 <= len(learner.gates) <= 4 and any("+" in g.layer for g in learner.gates)
    _assert_what_flies_never_gets_worse(learner, start, aircraft)
    with pytest.raises(ConfigError, match="layer order"):
        OnlineLearner(trained.config, "hrl", make_layers(trained, trained.tasks, 2, "t"), 12_000, order="sideways")
