"""`f16rl paper` on a tiny configuration: report numbers, resume, MCAP log, CLI errors."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.experiments.paper import protocol as paper
from f16rl.experiments.paper.results import paper_results
from f16rl.learning.config import LAYERS
from f16rl.learning.qtable_io import load_qtable

def _csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture
def tiny_run(tiny_paper_run) -> paper.PaperRun:
    """The session's tiny paper run (tests/conftest.py): FRL97711 and HRL, seed 7."""
    return tiny_paper_run


def test_stage_seeds_are_named_streams():
    a = paper.stage_seed(3, "hrl/q_delta_e/run0")
    assert a == paper.stage_seed(3, "hrl/q_delta_e/run0")
    assert a != paper.stage_seed(3, "hrl/q_delta_e/run1") != paper.stage_seed(4, "hrl/q_delta_e/run1")


def test_protocol_layers_bottom_up_on_best_run(tiny_run, tiny_paper_settings):
    names = [n for n, *_ in paper.training_stages(tiny_paper_settings)]
    assert names == ["frl97711"] + [f"hrl/{layer}/run{k}" for layer in LAYERS for k in range(2)]
    assert list(tiny_run.stages) == names
    for layer in LAYERS:
        runs = tiny_run.runs("hrl", layer)
        best = tiny_run.best("hrl", layer)
        assert (best.best_completed, best.best_score) == max((r.best_completed, r.best_score) for r in runs)
        assert len({r.seed for r in runs}) == len(runs)


def _stage(run: int, score: float, completed: bool) -> paper.StageResult:
    return paper.StageResult(f"hrl/h_gamma/run{run}", "hrl", "h_gamma", run, run, score, 0, 1, 1, 1, True, 1.0,
                             (), np.zeros(1), np.zeros(1), completed)


def test_best_run_is_a_completing_one_before_a_higher_score(tiny_paper_settings):
    run = paper.PaperRun("r", Path("."), 0, "linear", tiny_paper_settings, None)
    # run 0 scores highest but its best policy leaves the envelope; run 2 ties run 1
    for st in (_stage(0, -5.0, False), _stage(1, -20.0, True), _stage(2, -20.0, True), _stage(3, -30.0, True)):
        run.stages[st.name] = st
    assert run.best("hrl", "h_gamma").run == 1
    run.stages["hrl/h_gamma/run1"] = _stage(1, -20.0, False)
    assert run.best("hrl", "h_gamma").run == 2
    for k in (1, 2, 3):  # nobody completes: the score decides
        run.stages[f"hrl/h_gamma/run{k}"] = _stage(k, -20.0 - k, False)
    assert run.best("hrl", "h_gamma").run == 0


def test_best_completed_is_persisted_and_old_stage_files_read_as_false(tiny_run, tmp_path):
    name = "hrl/q_delta_e/run0"
    st = tiny_run.stages[name]
    js, npz = paper.stage_path(tiny_run.run_dir, name, ".json"), paper.stage_path(tiny_run.run_dir, name, ".npz")
    saved = json.loads(js.read_text())
    assert saved["best_completed"] is st.best_completed
    assert paper.load_stage(tiny_run.run_dir, name).best_completed is st.best_completed
    saved["best_completed"] = True
    old = paper.stage_path(tmp_path, name, ".json")
    old.parent.mkdir(parents=True)
    old.write_text(json.dumps(saved))
    paper.stage_path(tmp_path, name, ".npz").write_bytes(npz.read_bytes())
    assert paper.load_stage(tmp_path, name).best_completed is True
    del saved["best_completed"]  # a stage file from before the field existed
    old.write_text(json.dumps(saved))
    assert paper.load_stage(tmp_path, name).best_completed is False


def test_report_csvs_hold_the_computed_numbers(tiny_run):
    d = tiny_run.run_dir
    for name in ("report.md", "table6.csv", "table7.csv", "table8.csv", "table9.csv", "stages.csv",
                 "validation_plants.csv", "fig15_curves_q_delta_e.png", "fig13_curve_frl97711.png",
                 "fig14_visits_frl97711.png", "fig6_visits_q_err.png", "fig18_validation_linear.png"):
        assert (d / name).stat().st_size > 0, name
    stages = {r["stage"]: r for r in _csv(d / "stages.csv")}
    for name, st in tiny_run.stages.items():
        saved = json.loads((d / "stages" / (name.replace("/", "__") + ".json")).read_text())
        assert int(stages[name]["samples"]) == saved["samples"] == st.samples
    t7 = {(r["strategy"], r["layer"]): r for r in _csv(d / "table7.csv")}
    layer_means = [np.mean([r.samples for r in tiny_run.runs("hrl", layer)]) for layer in LAYERS]
    assert float(t7[("HRL", "total")]["ours_samples_mean"]) == pytest.approx(sum(layer_means), rel=1e-12)
    assert float(t7[("HRL", "q - delta_e")]["ours_score_mean"]) == pytest.approx(
        np.mean([r.best_score for r in tiny_run.runs("hrl", "q_delta_e")]))
    val = tiny_run.validation["linear"]["controllers"]
    t8 = [r for r in _csv(d / "table8.csv") if r["source"] == "ours"]
    assert {r["strategy"] for r in t8} == {"FRL97711", "HRL", "classical"}  # the cascade flies every validation
    for r in t8:
        assert float(r["test3"]) == pytest.approx(val[r["strategy"]]["scores"]["3"])
        assert float(r["average"]) == pytest.approx(val[r["strategy"]]["mean"])
    # Table 9 efficiency against the paper's FRL25 (ours did not run): (N25/N)*(e25/e)
    p25 = paper_results()["table9"]["FRL25"]
    t9 = {r["strategy"]: r for r in _csv(d / "table9.csv") if r["source"] == "ours"}
    n, e = sum(layer_means), val["HRL"]["mean"]
    assert float(t9["HRL"]["samples"]) == pytest.approx(n, rel=1e-12)
    assert float(t9["HRL"]["sample_efficiency"]) == pytest.approx(p25["samples"] / n * p25["error"] / e)
    md = (d / "report.md").read_text()
    # the thesis' claims table carries the computed numbers (no "target met / missed")
    assert f"| HRL {n / 1e6:.2f} M" in md and f"HRL {e:.1f}; FRL25 -" in md
    assert "meets the paper" not in md and "misses the paper" not in md
    assert "A[q, delta_e]" in md
    # counts are whole numbers in the CSVs and in report.md, the markdown titles are not CSV keys
    assert t9["HRL"]["samples"] == str(int(n)) and int(t7[("HRL", "q - delta_e")]["paper_samples"]) > 0
    assert all(r["samples"].isdigit() and r["steps"].isdigit() and r["episodes"].isdigit() for r in stages.values())
    lines = md.splitlines()
    titles = [lines[i - 1] for i, line in enumerate(lines) if line.startswith("|---")]
    assert titles and not [t for t in titles if re.search(r"\b[a-z]+_[a-z_]+\b", t)], titles
    stage_rows = [line.split(" | ") for line in lines if line.startswith("| hrl/") or line.startswith("| frl")]
    assert stage_rows and all(re.fullmatch(r"\d{1,3}(,\d{3})*", r[1]) for r in stage_rows)
    assert "| HRL | total |  | - | - | " + f"{round(sum(layer_means)):,d}" in md


def test_every_training_and_validation_episode_is_logged_and_replays(tiny_run):
    from f16rl.recording import open_log
    from f16rl.replay import replay_episode

    log = open_log(tiny_run.run_dir / "run.mcap")
    counts = log.counts()
    for name, st in tiny_run.stages.items():
        assert counts[(name, "training")] == st.episodes
    # 2 controllers + classical, tuning task 3 and held-out task 7
    assert sum(v for (s, k), v in counts.items() if k == "validation") == 6
    assert sum(v for (s, k), v in counts.items() if k == "evaluation") == 4 * len(tiny_run.stages)
    evals = [e for e in log.events if e["kind"] == "evaluation"]
    assert len(evals) == sum(len(st.curve) for st in tiny_run.stages.values())
    kinds = [i["kind"] for i in log.infos]
    for kind in ("training", "evaluation", "validation"):
        n = kinds.index(kind) + (3 if kind == "training" else 0)
        assert replay_episode(log, n).ok, kind
    # an upper-layer training episode (three layers logged, top first)
    n = next(i for i, info in enumerate(log.infos) if info["stage"] == "hrl/h_gamma/run0")
    r = replay_episode(log, n)
    assert r.ok and r.context.layers == ("h_gamma", "gamma_q", "q_delta_e")


def test_run_mcap_keeps_each_flights_series_as_a_digest_that_replay_checks(tiny_run, tmp_path):
    """Log format 3.2: a paper run's run.mcap stores no 100 Hz series (the flight logs beside it do);
    each evaluation and validation episode's info keeps the series' digest, and replay re-flies the
    episode and checks it: the same flight in the flight log has those very series bytes, and a
    digest changed by one character fails the replay."""
    import dataclasses

    from f16rl.recording import open_log
    from f16rl.recording.series import series_digest
    from f16rl.replay import replay_episode

    log = open_log(tiny_run.run_dir / "run.mcap")
    assert not log.series_topics
    flown = [n for n, i in enumerate(log.infos) if i["kind"] in ("evaluation", "validation")]
    assert flown
    for n in (flown[0], flown[-1]):
        r = replay_episode(log, n)
        assert r.ok and r.checks["series.sha256"], r.mismatches
    # the flight log holds the series whose digest run.mcap kept (same flight, same task and score)
    flights = open_log(tiny_run.run_dir / "validation_linear.mcap")
    n = next(n for n in flown if log.infos[n]["kind"] == "validation" and log.infos[n]["plant"] == "linear")
    info = log.infos[n]
    (m,) = [k for k, i in enumerate(flights.infos) if i["stage"] == info["stage"] and i["extra"]["task"] ==
            info["extra"]["task"] and i["strategy"] == info["strategy"]]
    stored = flights.episode(m).series
    digest = info["extra"]["series"]
    assert series_digest(digest["columns"], [stored[c] for c in digest["columns"]]) == digest["sha256"]
    # a changed digest: the replay says the series differs
    ep = log.episode(n)
    bad = dict(digest, sha256=digest["sha256"][:-1] + ("0" if digest["sha256"][-1] != "0" else "1"))
    forged = dataclasses.replace(ep, info={**ep.info, "extra": {**ep.info["extra"], "series": bad}})
    real = log.episode
    log.episode = lambda k: forged if k == n else real(k)
    r = replay_episode(log, n)
    assert not r.ok and not r.checks["series.sha256"] and any("digest" in x for x in r.mismatches)


def test_resume_after_interrupt_equals_uninterrupted(tmp_path, tiny_run, tiny_paper_settings, tiny_paper_seed,
                                                     monkeypatch):
    class Stop(KeyboardInterrupt):
        pass

    # numba's kernels are loaded right before the first stage this invocation trains, so that
    # stage's wall time and samples/s count training only
    loaded = []
    load = paper._load_kernels
    monkeypatch.setattr(paper, "_load_kernels", lambda run, model: (loaded.append(len(run.stages)), load(run, model)))

    def stop_after_third(name):
        if name == "hrl/q_delta_e/run1":
            raise Stop

    run = paper.prepare_run(tmp_path, seed=tiny_paper_seed, settings=tiny_paper_settings)
    with pytest.raises(Stop):
        paper.execute(run, progress=False, on_stage_done=stop_after_third)
    assert not (run.run_dir / "report.md").exists()
    resumed = paper.execute(paper.prepare_run(tmp_path, resume=run.run_id), progress=False)
    assert resumed.resumed_stages == ["frl97711", "hrl/q_delta_e/run0", "hrl/q_delta_e/run1"]
    assert loaded == [0, 3]
    assert (run.run_dir / "run.resume1.mcap").exists()
    for name, st in tiny_run.stages.items():
        other = resumed.stages[name]
        assert other.seed == st.seed and other.samples == st.samples and other.best_score == st.best_score
        a = load_qtable(tiny_run.run_dir / "stages" / (name.replace("/", "__") + ".npz"))
        b = load_qtable(run.run_dir / "stages" / (name.replace("/", "__") + ".npz"))
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.policy, b.policy)
    for c in ("HRL", "FRL97711"):
        assert resumed.validation["linear"]["controllers"][c]["scores"] == \
            tiny_run.validation["linear"]["controllers"][c]["scores"]


@pytest.mark.parametrize("argv, needle", [
    (["paper", "--plant", "moon"], "argument --train-plant/--plant: invalid choice: 'moon'"),
    (["paper", "--train-plant", "jsbsim", "--no-jsbsim"], "validated on linear and jsbsim"),
    (["paper", "--resume", "nope"], "no run 'nope'"),
    (["paper", "--runs", "0"], "--runs"),
])
def test_cli_errors_exit_2(tmp_path, capsys, argv, needle):
    assert main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_cli_bad_config_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[training]\nmax_samples = -1\n")
    assert main(["paper", "--config", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "error" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_stage_is_done_only_when_its_log_records_are(tmp_path, tiny_paper_settings, tiny_paper_seed, monkeypatch):
    """Issue 25 item 7: the stage's files were saved before its last log records (the best
    policy's evaluation episodes, the tables): a full disk between the two left a finished
    stage whose records a resume never wrote."""
    import errno

    from f16rl.replay.training_log import TrainingLog

    finish = TrainingLog.finish

    def full_disk(self, result):
        raise OSError(errno.ENOSPC, "No space left on device")

    run = paper.prepare_run(tmp_path, seed=tiny_paper_seed, settings=tiny_paper_settings)
    first = paper.training_stages(tiny_paper_settings)[0][0]
    monkeypatch.setattr(TrainingLog, "finish", full_disk)
    with pytest.raises(OSError):
        paper.execute(run, progress=False)
    assert paper.load_stage(run.run_dir, first) is None  # not done: its records were not written
    monkeypatch.setattr(TrainingLog, "finish", finish)
    done = paper.execute(paper.prepare_run(tmp_path, resume=run.run_id), progress=False)
    assert first in done.stages and first not in done.resumed_stages
    from f16rl.recording import open_log

    logs = sorted(run.run_dir.glob("run*.mcap"))
    events = [e for p in logs for e in open_log(p).events]
    assert any(first in json.dumps(e) and "stage_done" in json.dumps(e) for e in events)


def test_a_deeply_nested_run_description_is_one_line(tmp_path, capsys):
    """Issue 25 item 13: a run.json (or seeds.json) nested deeper than the JSON parser's
    recursion limit was a RecursionError traceback."""
    deep = "[" * 100000 + "]" * 100000
    for folder, name in (("r1", "run.json"), ("m1", "seeds.json")):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / name).write_text(deep)
        assert main(["paper", "--out", str(tmp_path), "--resume", folder]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "description" in err[0] and "Traceback" not in err[0]


@pytest.mark.parametrize("field, value", [("samples", 10**400), ("samples", -1), ("steps", 1.5), ("seed", True),
                                          ("best_score", float("inf")), ("wall_time_s", "x")])
def test_a_stage_record_out_of_range_is_damaged_not_an_overflow(tiny_run, tmp_path, field, value):
    """Issue 25 item 15: `"samples": 10**400` gave an OverflowError traceback on resume."""
    import shutil

    run_dir = tmp_path / tiny_run.run_dir.name
    shutil.copytree(tiny_run.run_dir / "stages", run_dir / "stages")
    name = next(iter(tiny_run.stages))
    js = paper.stage_path(run_dir, name, ".json")
    d = json.loads(js.read_text())
    d[field] = value
    js.write_text(json.dumps(d))
    from f16rl.errors import ConfigError

    with pytest.raises(ConfigError, match="damaged|not a count|not a finite number"):
        paper.load_stage(run_dir, name)


def test_a_stage_q_table_of_another_shape_than_the_config_makes_is_refused(tiny_run, tmp_path):
    """Issue 25 item 15: a Q-table of shape (3, 25), consistent in itself, loaded and was reported."""
    import shutil

    from f16rl.errors import ConfigError
    from f16rl.learning.problem import table_shape
    run_dir = tmp_path / tiny_run.run_dir.name
    shutil.copytree(tiny_run.run_dir / "stages", run_dir / "stages")
    name, st = next(iter(tiny_run.stages.items()))
    assert paper.load_stage(run_dir, name, tiny_run.config).best_policy.shape == \
        (table_shape(tiny_run.config, st.task, st.strategy)[0],)
    npz = paper.stage_path(run_dir, name, ".npz")
    with np.load(npz) as z:
        meta = z["meta"]
    with open(npz, "wb") as f:  # consistent in itself: Q, policy and visits of 3 states, 25 actions
        np.savez(f, q=np.zeros((3, 25)), policy=np.zeros(3, dtype=np.int64), final_q=np.zeros((3, 25)),
                 visits=np.zeros((3, 25), dtype=np.int64), meta=meta)
    js = paper.stage_path(run_dir, name, ".json")
    d = json.loads(js.read_text())
    d.pop("npz_digest", None)  # a stage record from before digests: only the shape can tell
    js.write_text(json.dumps(d))
    with pytest.raises(ConfigError, match=r"shape \(3, 25\), the run's config makes"):
        paper.load_stage(run_dir, name, tiny_run.config)


def test_a_resume_leaves_the_killed_runs_log_readable(tmp_path, tiny_paper_settings, tiny_paper_seed):
    """Issue 25 item 21: after a SIGKILL and a successful resume, run.mcap stayed truncated (and
    `logs info` said so) until recovered by hand."""
    from f16rl.recording import open_log

    run = paper.execute(paper.prepare_run(tmp_path, seed=tiny_paper_seed, settings=tiny_paper_settings),
                        progress=False)
    log = run.run_dir / "run.mcap"
    n_before = len(open_log(log).infos)
    data = log.read_bytes()
    log.write_bytes(data[: len(data) * 2 // 3])  # the process killed mid-write
    last = list(run.stages)[-1]
    paper.stage_path(run.run_dir, last, ".json").unlink()  # its last stage unfinished
    from f16rl.errors import LogError

    with pytest.raises(LogError, match="truncated"):
        open_log(log)  # strict read
    paper.execute(paper.prepare_run(tmp_path, resume=run.run_id), progress=False)
    sealed = open_log(log)  # a valid, indexed file again: its completed episodes
    assert 0 < len(sealed.infos) < n_before
    assert log.read_bytes()[-8:] == data[-8:]  # ends with MCAP's magic like any finished log
    assert (run.run_dir / "run.resume1.mcap").is_file()
