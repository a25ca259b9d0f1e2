"""Adversarial review items 14, 16 and 25.

14: the pendulum config's values multiply to what a study plans; a plan past the limits of
    ``f16rl.experiments.pendulum.config`` (or a wrongly typed value) is one line, exit 2, and
    no run folder.
16: a paper run's stage Q-table files are checked against the sha256 their stage records hold
    on every load (resume, the report, ``f16rl validate``, ``f16rl adapt``); a rewritten file is
    one line naming it, exit 2; stage records from before the digest still load.
25: bad numbers in a trim file reach the user as one line, never numpy RuntimeWarnings (or a
    traceback) before it.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import warnings

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments.pendulum import config as PC
from f16rl.experiments.pendulum.config import config_text, load_config, load_config_text

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")  # gymnasium's own notices


def _one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "Warning" not in err, err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# -- 14: the pendulum study's size ----------------------------------------------------------

_TEXT = config_text()


def _edit(*pairs: tuple[str, str]) -> str:
    text = _TEXT
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


#: each value in its range, together 255 x 255 x 255 pairs at 100000 samples per pair: 8.3e9
#: episodes of one run (before: an ArrayMemoryError after the run folder existed)
HUGE = _edit(("samples_per_pair = 400", "samples_per_pair = 100000"), ("theta_bins = 25", "theta_bins = 255"),
             ("thdot_bins = 25 ", "thdot_bins = 255 "),
             ("sweep_torque_bins = [15, 10, 6, 4]", "sweep_torque_bins = [255]"))
#: 1e7 episodes between two evaluations of one run: one kernel call's buffers of 25 GB
ONE_CHUNK = _edit(("table54_episodes = 10000", "table54_episodes = 10000000"), ("runs = 5 ", "runs = 1 "),
                  ("curve_points = 20", "curve_points = 1"))
#: few episodes, but 21 runs of 255 x 255 x 255(+1) pairs of tables kept for the report
PAIRS = _edit(("theta_bins = 25", "theta_bins = 255"), ("thdot_bins = 25 ", "thdot_bins = 255 "),
              ("torque_bins = 4 ", "torque_bins = 255 "), ("table54_episodes = 10000", "table54_episodes = 1"),
              ("samples_per_pair = 400", "samples_per_pair = 1"),
              ("sweep_torque_bins = [15, 10, 6, 4]", "sweep_torque_bins = [2]"),
              ("figure_torque_bins = 25", "figure_torque_bins = 2"))


@pytest.mark.fast
def test_the_plan_size_counts_the_runs_study_plan_makes():
    from f16rl.experiments.pendulum.study import plan

    cfg = load_config()
    for quick, runs in ((False, None), (True, None), (False, 100), (True, 7), (False, 1)):
        assert cfg.planned_runs(quick, runs) == [(j.episodes, j.method.n_actions) for j in plan(cfg, quick, runs)]
    size = cfg.plan_size()
    assert (size.runs, size.episodes) == (36, 400_000)  # the packaged study, README's 407 k with the test sets
    assert size.steps <= PC.MAX_PLAN_STEPS and cfg.plan_size(False, 100).steps <= PC.MAX_PLAN_STEPS


@pytest.mark.fast
@pytest.mark.parametrize("text, needle", [
    (HUGE, "plant steps"), (ONE_CHUNK, "training episodes between two evaluations"),
    (PAIRS, "state-action pairs"),
])
def test_values_each_in_range_that_plan_too_much_are_refused_at_load(text, needle):
    with pytest.raises(ConfigError, match=needle) as exc:
        load_config_text(text, "c.toml")
    msg = str(exc.value)
    assert msg.startswith("c.toml: the study (") and "\n" not in msg


@pytest.mark.fast
@pytest.mark.parametrize("pair, needle", [
    (("15 = [18750, -286.0, 18.0]", "15 = {a = 1}"), "[thesis.table53] 15: expected [episodes, mean, std]"),
    (("pd = [0, -265.0, 0.0]", "pd = {a = 1}"), "[thesis.table54] pd: expected [episodes, mean, std]"),
    (("table54_episodes = 10000", "table54_episodes = 1e400"), "[study] table54_episodes: expected an integer"),
    (("15 = [18750, -286.0, 18.0]", "15 = [1e400, -286.0, 18.0]"), "[thesis.table53] 15: expected"),
    # str.isdigit takes a superscript two, int() does not (a ValueError traceback before)
    (("15 = [18750", '"\u00b2" = [18750'), "[thesis.table53] \u00b2: expected torque bins"),
    (("15 = [18750", '"1' + "0" * 5000 + '" = [18750'), "expected torque bins (an integer in [2, 255])"),
])
def test_wrong_types_are_one_line_naming_the_key(pair, needle):
    with pytest.raises(ConfigError) as exc:
        load_config_text(_edit(pair), "c.toml")
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg


@pytest.mark.parametrize("text, argv, needle", [
    (HUGE, [], "plant steps"),
    (ONE_CHUNK, [], "between two evaluations"),
    (_edit(("15 = [18750, -286.0, 18.0]", "15 = {a = 1}")), [], "[thesis.table53] 15"),
    (_edit(("table54_episodes = 10000", "table54_episodes = 1e400")), [], "[study] table54_episodes"),
    (_edit(("15 = [18750", '"\u00b2" = [18750')), [], "torque bins"),
    # a file within the limits whose plan with --runs 4 is not: 6e7 episodes, 1.2e10 steps
    (_edit(("table54_episodes = 10000", "table54_episodes = 5000000"), ("runs = 5 ", "runs = 1 "),
           ("curve_points = 20", "curve_points = 100")), ["--runs", "4"], "with --runs 4: the study (4 runs"),
    # the seed sets overlap: found by the study before, after its run folder existed
    (_edit(("train_first = 100_000", "train_first = 10")), [], "overlap the test seeds"),
])
def test_pendulum_cli_bad_config_one_line_exit_2_no_folder(tmp_path, capsys, text, argv, needle):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text, encoding="utf-8")
    out = tmp_path / "DIR"
    assert main(["pendulum", "--config", str(cfg), "--out", str(out), "--no-progress"] + argv) == 2
    _one_line(capsys, needle)
    assert not out.exists()


# -- 16: stage files checked against their records --------------------------------------------


@pytest.fixture
def run_copy(tiny_paper_run, tmp_path):
    """A copy of the session's finished tiny paper run (its folder is never written)."""
    dst = tmp_path / "out" / tiny_paper_run.run_id
    shutil.copytree(tiny_paper_run.run_dir, dst)
    return dst


def _best_stage(run_dir) -> str:
    from f16rl.experiments.paper import protocol as paper

    run = paper.prepare_run(run_dir.parent, resume=run_dir.name)
    for name, *_ in paper.training_stages(run.settings):
        run.stages[name] = paper.load_stage(run_dir, name)
    return run.best("hrl", "q_delta_e").name


def _rewrite_policy(npz) -> np.ndarray:
    """The stage file rewritten with another policy, every action in range (what a hand edit or
    another tool could leave); returns the new policy."""
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    n_actions = arrays["q"].shape[1]
    arrays["policy"] = (arrays["policy"] + 1) % n_actions
    with open(npz, "wb") as f:
        np.savez(f, **arrays)
    return arrays["policy"]


def test_every_stage_record_holds_the_sha256_of_its_npz(tiny_paper_run):
    from f16rl.experiments.paper import protocol as paper

    for name, st in tiny_paper_run.stages.items():
        npz = paper.stage_path(tiny_paper_run.run_dir, name, ".npz")
        digest = "sha256:" + hashlib.sha256(npz.read_bytes()).hexdigest()
        record = json.loads(paper.stage_path(tiny_paper_run.run_dir, name, ".json").read_text())
        assert record["npz_digest"] == digest == st.npz_digest, name
        assert paper.load_stage(tiny_paper_run.run_dir, name).npz_digest == digest


def test_a_rewritten_stage_file_is_refused_by_every_loader(run_copy):
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper.controllers import load_controller

    name = _best_stage(run_copy)
    npz = paper.stage_path(run_copy, name, ".npz")
    recorded = json.loads(paper.stage_path(run_copy, name, ".json").read_text())["npz_digest"]
    assert paper.load_stage_qtable(run_copy, name, recorded).policy.shape
    _rewrite_policy(npz)
    for load in (lambda: paper.load_stage(run_copy, name), lambda: load_controller(run_copy, "hrl"),
                 lambda: paper.load_stage_qtable(run_copy, name, recorded)):
        with pytest.raises(ConfigError) as exc:
            load()
        msg = str(exc.value)
        assert msg.startswith(f"{npz}: the Q-table file differs from what its stage record") and "\n" not in msg
    # the other stages still load
    assert paper.load_stage(run_copy, "frl97711") is not None


def test_validate_and_adapt_refuse_a_rewritten_stage_file_exit_2(run_copy, capsys):
    from f16rl.experiments.paper import protocol as paper

    name = _best_stage(run_copy)
    _rewrite_policy(paper.stage_path(run_copy, name, ".npz"))
    out = run_copy.parent / "DIR"
    assert main(["validate", "--from", str(run_copy), "--controllers", "hrl", "--altitudes-ft", "15000",
                 "--speeds-fps", "500", "--scales", "none", "--tasks", "3", "--no-log", "--no-progress",
                 "--out", str(out)]) == 2
    _one_line(capsys, name.replace("/", "__") + ".npz", "differs from what its stage record")
    assert main(["adapt", "--from", str(run_copy), "--scenario", "elevator-half", "--out", str(out)]) == 2
    _one_line(capsys, name.replace("/", "__") + ".npz", "differs from what its stage record")
    assert not out.exists()


def test_stage_records_from_before_the_digest_load_unchecked(run_copy):
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper.controllers import load_controller

    for js in (run_copy / "stages").glob("*.json"):
        d = json.loads(js.read_text())
        if isinstance(d, dict) and "curve" in d:  # a training stage's record
            d.pop("npz_digest")
            js.write_text(json.dumps(d))
    name = _best_stage(run_copy)
    policy = _rewrite_policy(paper.stage_path(run_copy, name, ".npz"))
    st = paper.load_stage(run_copy, name)
    assert st.npz_digest is None and np.array_equal(st.best_policy, policy)
    assert np.array_equal(load_controller(run_copy, "hrl").policy["q_delta_e"], policy)


@pytest.mark.parametrize("digest", [5, "sha256:xyz", ["sha256:" + "0" * 64]])
def test_a_malformed_digest_is_a_damaged_stage_record(run_copy, digest):
    from f16rl.experiments.paper import protocol as paper

    js = paper.stage_path(run_copy, "frl97711", ".json")
    d = json.loads(js.read_text())
    d["npz_digest"] = digest
    js.write_text(json.dumps(d))
    with pytest.raises(ConfigError, match="damaged stage record"):
        paper.load_stage(run_copy, "frl97711")


# -- 25: trim files' bad numbers are one line, without numpy warnings -----------------------

def _trim(tmp_path, edit) -> str:
    from f16rl.model.trimfile import default_trim_path

    d = json.loads(default_trim_path().read_text())
    text = edit(d)
    p = tmp_path / "t.json"
    p.write_text(text if isinstance(text, str) else json.dumps(d))
    return str(p)


def _scale_a(c):
    def edit(d):
        d["linear_model"]["A"] = [[c * v for v in row] for row in d["linear_model"]["A"]]
    return edit


def _scale_b(c):
    def edit(d):
        d["linear_model"]["B"] = [[c * v for v in row] for row in d["linear_model"]["B"]]
    return edit


def _huge_int(key):
    def edit(d):
        if key == "A":
            d["linear_model"]["A"][0][0] = 12345
            return json.dumps(d).replace("[[12345,", "[[" + "9" * 400 + ",", 1)
        d["trim_point"][key] = 12345
        return json.dumps(d).replace(f'"{key}": 12345', f'"{key}": ' + "9" * 400, 1)
    return edit


def _inf_entry(d):
    d["linear_model"]["A"][3][3] = float("inf")


@pytest.mark.parametrize("command", ["design", "compare"])
@pytest.mark.parametrize("edit, needle", [
    (_inf_entry, "linear model A must be a finite 9x9 matrix"),
    # a JSON integer past 1e308: OverflowError tracebacks before
    (_huge_int("A"), "malformed trim file (OverflowError"),
    (_huge_int("V_fps"), "malformed trim file (OverflowError"),
])
def test_trim_reader_bad_numbers_one_line(tmp_path, capsys, command, edit, needle):
    trim = _trim(tmp_path, edit)
    out = tmp_path / "o.toml" if command == "design" else tmp_path / "o"
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert main([command, "--trim", trim, "--out", str(out)]) == 2
    _one_line(capsys, needle)
    assert not out.exists()


@pytest.mark.parametrize("command, edit, needle", [
    # finite entries whose 100 Hz step overflows: RuntimeWarnings before its one line (design),
    # NaN flights and exit 0 (compare); the trim reader refuses it for every command
    ("design", _scale_a(1e160), "100 Hz step is not finite"),
    ("compare", _scale_a(1e160), "100 Hz step is not finite"),
    # a subnormal B: gains of 1e320 (inf), a LinAlgError traceback before
    ("design", _scale_b(1e-320), "has no usable gain"),
])
def test_design_bad_model_one_line_no_runtime_warning(tmp_path, capsys, command, edit, needle):
    trim = _trim(tmp_path, edit)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")  # a warning the session showed at that line before counts too
        out = (["--out", str(tmp_path / "o.toml")] if command == "design"
               else ["--no-plot", "--out", str(tmp_path / "o")])
        assert main([command, "--trim", trim, *out]) == 2
    assert not [w for w in seen if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in seen]
    _one_line(capsys, needle)
    assert not (tmp_path / "o.toml").exists() and not (tmp_path / "o").exists()


@pytest.mark.fast
def test_the_form_check_refuses_an_overflowing_model_without_warnings(hand_model):
    """reduction() under np.errstate; its consistency test NaN-safe (an overflow to inf - inf
    is NaN, which a "> tol" test let through)."""
    from dataclasses import replace

    from f16rl.model.forms import reduction

    big = replace(hand_model, A=hand_model.A * 1e160)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ConfigError, match="gamma/gamma_dot rows"):
            reduction(big)
        assert reduction(hand_model).shape == (9, 7)
