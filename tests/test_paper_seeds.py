"""Issue 10 item 3: many seeds of `f16rl paper` on Dask distributed. The statistics on known
inputs; the seeds spec; a 2-worker LocalCluster gives bit for bit the results of the same seeds
run one by one; an interrupted multi-seed run stops cleanly and its resume re-submits only the
seeds that did not finish; bad input is one line, exit 2, nothing written.

The cluster is started inside a fixture (its workers are spawned processes: nothing may start
one on import)."""

from __future__ import annotations

import csv
import io
import json
import math
import signal
import socket
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from f16rl import interrupts
from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments.common.seedstats import seed_stats
from f16rl.experiments.paper import multiseed_report as M
from f16rl.experiments.paper import protocol as paper
from f16rl.experiments.paper import seeds
from f16rl.learning.qtable_io import load_qtable

TINY = paper.PaperSettings(runs_per_layer=1, strategies=("hrl",), max_samples={"hrl": 24_000},
                           validation_plants=("linear",), validation_tasks=(3,), name="seeds-test",
                           heldout_tasks=(7,))
SEEDS = (3, 4)


def _csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# -- the statistics -----------------------------------------------------------------------

def test_seed_stats_known_values():
    st = seed_stats([1.0, 2.0, 3.0, 4.0, 5.0])
    assert st.n == 5 and st.mean == 3.0
    assert st.std == pytest.approx(math.sqrt(2.5), rel=1e-15)  # sample std, ddof 1
    assert st.t == pytest.approx(2.7764451051977987, rel=1e-12)  # t(0.975, 4)
    half = 2.7764451051977987 * math.sqrt(2.5) / math.sqrt(5)  # = 1.9632432...
    assert (st.ci_low, st.ci_high) == (pytest.approx(3 - half, rel=1e-12), pytest.approx(3 + half, rel=1e-12))
    assert st.ci_low == pytest.approx(1.0367568, abs=1e-6) and st.half_width == pytest.approx(half)
    two = seed_stats([-20.0, -30.0])  # t(0.975, 1) = 12.7062...
    assert two.mean == -25.0 and two.std == pytest.approx(math.sqrt(50))
    assert two.ci_high == pytest.approx(-25.0 + 12.706204736174707 * math.sqrt(50) / math.sqrt(2), rel=1e-12)
    assert seed_stats([2.0, 2.0, 2.0]).std == 0.0 == seed_stats([2.0, 2.0, 2.0]).half_width
    one = seed_stats([7.0, None, float("nan")])  # missing values are left out
    assert one.n == 1 and one.mean == 7.0 and math.isnan(one.std) and math.isnan(one.ci_low)
    assert seed_stats([]).n == 0
    assert seed_stats([1.0, 2.0, 3.0], confidence=0.9).t == pytest.approx(2.919985580355516, rel=1e-12)


def test_tables_combine_rows_by_key_and_keep_the_paper_rows_once():
    header = ["strategy", "source", "samples", "error", "sample_efficiency"]
    tables = {s: (header, [["HRL", "ours", 10.0 * (s + 1), -20.0 - s, None],
                           ["HRL", "paper", 10350469.0, -35.3, 34.1]]) for s in (0, 1, 2)}
    table = M.combine("table9", tables)
    h, rows = M.csv_rows(table)
    assert h == ["seed", "stat"] + header
    assert [r[:2] for r in rows] == [[0, "value"], [1, "value"], [2, "value"], ["", "n"], ["", "mean"], ["", "std"],
                                     ["", "ci95_low"], ["", "ci95_high"], ["", "paper"]]
    by = {r[1]: r for r in rows}
    assert by["mean"][4:6] == [20.0, -21.0] and by["n"][4] == 3 and by["mean"][6] is None
    assert by["std"][5] == pytest.approx(1.0) and by["paper"][2:] == ["HRL", "paper", 10350469.0, -35.3, 34.1]
    _, md = M.md_rows(table)
    ours = md[0]
    half = 4.302652729911275 * 1.0 / math.sqrt(3)  # t(0.975, 2)
    assert ours[3] == f"-21.00 +/- 1.00 [{-21 - half:.2f}, {-21 + half:.2f}]" and ours[4] == "-"
    assert ours[2] == "20 +/- 10 [-5, 45]"  # a count column: whole numbers


# -- the seeds spec -------------------------------------------------------------------------

@pytest.mark.parametrize("spec, expected", [("3", (0, 1, 2)), ("0,3,7", (0, 3, 7)), ("0-4", (0, 1, 2, 3, 4)),
                                            ("5-5", (5,)), ("0-2,10", (0, 1, 2, 10)), (" 1 , 2 ", (1, 2))])
def test_parse_seeds(spec, expected):
    assert seeds.parse_seeds(spec) == expected


@pytest.mark.parametrize("spec", ["", "0", "-1", "a", "3-1", "1,1", "0-3,2", "1001", "0-1000", "1.5", "1,,2",
                                  str(2**63), "\uff13", "0-\uff19"])
def test_parse_seeds_refuses(spec):
    with pytest.raises(ConfigError, match="--seeds"):
        seeds.parse_seeds(spec)


# -- Dask against one by one ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def client():
    """A 2-worker LocalCluster for this module (started here, never on import)."""
    with seeds.dask_client(None, workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def sequential(tmp_path_factory) -> dict[int, paper.PaperRun]:
    """The same seeds run one by one in this process: prepare_run + execute."""
    out = tmp_path_factory.mktemp("sequential")
    return {s: paper.execute(paper.prepare_run(out, seed=s, settings=TINY), progress=False) for s in SEEDS}


def _same_run(a: paper.PaperRun, b: paper.PaperRun) -> None:
    """Bit for bit: every stage's tables, policies, counts and scores, every validation score."""
    assert list(a.stages) == list(b.stages)
    for name, st in a.stages.items():
        other = b.stages[name]
        for f in ("seed", "best_score", "samples_to_best", "samples", "steps", "episodes", "converged", "curve"):
            assert getattr(st, f) == getattr(other, f), (name, f)
        qa = load_qtable(paper.stage_path(a.run_dir, name, ".npz"))
        qb = load_qtable(paper.stage_path(b.run_dir, name, ".npz"))
        np.testing.assert_array_equal(qa.q, qb.q)
        np.testing.assert_array_equal(qa.policy, qb.policy)
    for p in a.settings.validation_plants:
        va, vb = a.validation[p], b.validation[p]
        for part in ("controllers",):
            assert {k: c["scores"] for k, c in va[part].items()} == {k: c["scores"] for k, c in vb[part].items()}
        assert {k: c["scores"] for k, c in va["heldout"]["controllers"].items()} == \
            {k: c["scores"] for k, c in vb["heldout"]["controllers"].items()}


def test_dask_runs_equal_the_same_seeds_one_by_one(client, sequential, tmp_path):
    multi = seeds.prepare_multi(tmp_path, SEEDS, settings=TINY)
    done = []
    seeds.execute_multi(multi, client, progress=False, on_task_done=done.append)
    assert sorted(r["seed"] for r in done) == list(SEEDS) and all(r["status"] == "done" for r in done)
    for s in SEEDS:
        run = multi.runs[s]
        assert run.run_dir.parent == multi.run_dir and (run.run_dir / "run.mcap").is_file()
        assert (run.run_dir / "report.md").is_file() and paper.is_complete(run)
        _same_run(run, sequential[s])
    # the aggregate: per-seed rows as each seed's own table, then the statistics over them
    d = multi.run_dir
    for name in M.KEYS:  # train_fly: only runs trained on JSBSim have it
        assert (d / f"{name}.csv").is_file() == (name != "train_fly"), name
    rows = [r for r in _csv(d / "table9_sets.csv") if r["strategy"] == "HRL" and r["task_set"] == "heldout"]
    vals = {r["seed"]: float(r["error"]) for r in rows if r["stat"] == "value"}
    assert vals == {str(s): sequential[s].validation["linear"]["heldout"]["controllers"]["HRL"]["mean"] for s in SEEDS}
    stats = {r["stat"]: float(r["error"]) for r in rows if r["stat"] != "value"}
    expected = seed_stats(list(vals.values()))
    assert stats == {"n": 2, "mean": expected.mean, "std": expected.std, "ci95_low": expected.ci_low,
                     "ci95_high": expected.ci_high}
    def hrl(path):
        return [r for r in _csv(path) if r["strategy"] == "HRL" and r["source"] == "ours"]

    for s in SEEDS:  # a seed's rows are its own table's rows
        row = next(r for r in hrl(d / "table8.csv") if r["seed"] == str(s))
        own = hrl(multi.runs[s].run_dir / "table8.csv")[0]
        assert {k: v for k, v in row.items() if k not in ("seed", "stat")} == own
    stages = _csv(d / "stages.csv")
    assert len(stages) == sum(len(multi.runs[s].stages) for s in SEEDS)
    md = (d / "report.md").read_text()
    assert "over 2 seeds" in md and "t(0.975, 1) = 12.7062" in md and "+/-" in md
    assert seeds.is_complete(seeds.open_multi(tmp_path, multi.run_id))


def test_interrupt_stops_cleanly_and_resume_resubmits_only_unfinished(client, sequential, tmp_path):
    """Ctrl-C after the first finished task (one task per stage: many are still to come), then
    --resume: only the tasks that had not finished run, and the seeds end as one by one."""
    from f16rl.recording import open_log

    multi = seeds.prepare_multi(tmp_path, SEEDS, settings=TINY)
    lines, first = io.StringIO(), []

    def ctrl_c_after_first(res):  # as a terminal's Ctrl-C, through the project's handler
        first.append(res)
        signal.raise_signal(signal.SIGINT)

    with interrupts.handling(), pytest.raises(interrupts.Interrupted):
        seeds.execute_multi(multi, client, split="stages", progress=False, on_task_done=ctrl_c_after_first,
                            stream=lines)
    assert "stopping the seed runs at their next safe point" in lines.getvalue()
    assert (multi.run_dir / seeds.STOP_FILE).is_file() and not (multi.run_dir / "report.md").exists()
    parts = {(s, st) for s in SEEDS for st, _ in seeds.parts(multi.seed_run(s), "stages")}
    finished = {(s, st) for s, st in parts if st and paper.stage_path(multi.seed_run(s).run_dir, st, ".json").exists()}
    # the first layer's two runs were the only tasks: the other one stopped or finished
    assert (first[0]["seed"], first[0]["stage"]) in finished and len(finished) <= 2
    for s in SEEDS:
        r = multi.seed_run(s)
        assert not paper.is_complete(r)
        for log in r.run_dir.glob("*.mcap"):  # stopped at a safe point: every log closed cleanly
            open_log(log)
    again = []
    resumed = seeds.execute_multi(seeds.open_multi(tmp_path, multi.run_id), client, split="stages", progress=False,
                                  on_task_done=again.append)
    assert sorted((r["seed"], r["stage"] or "") for r in again) == \
        sorted((s, st or "") for s, st in parts - finished)  # only the tasks that had not finished
    assert all(r["status"] == "done" for r in again)
    assert not (multi.run_dir / seeds.STOP_FILE).exists() and (multi.run_dir / "report.md").is_file()
    for s in SEEDS:
        _same_run(resumed.runs[s], sequential[s])


def test_stages_of_one_run_side_by_side_equal_the_run_one_by_one(client, tiny_paper_run, tiny_paper_settings,
                                                                   tiny_paper_seed, tmp_path):
    """--parallel stages: the runs of a layer, the flat run and the validation plants as tasks,
    layers bottom-up; the same run as the session's tiny run (one process, stage after stage)."""
    from f16rl.recording import open_log

    order = []
    run = paper.prepare_run(tmp_path, seed=tiny_paper_seed, settings=tiny_paper_settings)
    done = seeds.execute_stages(run, client, progress=False, on_task_done=lambda r: order.append(r["stage"]))
    names = [n for n, *_ in paper.training_stages(tiny_paper_settings)]
    assert sorted(order[:-1], key=str) == sorted(names + ["validation/linear"]) and order[-1] is None
    for layer, below in (("gamma_q", "q_delta_e"), ("h_gamma", "gamma_q")):  # bottom-up
        assert max(order.index(f"hrl/{below}/run{k}") for k in range(2)) < \
            min(order.index(f"hrl/{layer}/run{k}") for k in range(2))
    assert order.index("validation/linear") > max(order.index(n) for n in names)
    _same_run(done, tiny_paper_run)
    assert paper.is_complete(done) and not (run.run_dir / "run.mcap").exists()
    for name, st in done.stages.items():  # each stage logged to its own file
        log = open_log(run.run_dir / (paper.stage_log_name(name) + ".mcap"))
        assert log.counts()[(name, "training")] == st.episodes
    # the same tables as the run made one stage after the other
    for table in ("table6.csv", "table7.csv", "table8.csv", "table9.csv", "table8_heldout.csv", "table9_sets.csv"):
        assert (run.run_dir / table).read_bytes() == (tiny_paper_run.run_dir / table).read_bytes(), table


def test_jsbsim_trained_seeds_on_workers_equal_them_one_by_one(client, tmp_path):
    """--train-plant jsbsim --seeds 3,4 --parallel stages: the twins' stages first, then the JSBSim
    stages, on two worker processes; bit for bit the same seeds trained on JSBSim one by one in
    this process (JSBSim training is deterministic across processes), twins included."""
    pytest.importorskip("jsbsim")
    from dataclasses import replace

    tiny = replace(TINY, max_samples={"hrl": 6_000}, validation_plants=("linear", "jsbsim"), name="seeds-jsb")
    one = {s: paper.execute(paper.prepare_run(tmp_path / "one", seed=s, plant="jsbsim", settings=tiny),
                            progress=False, record=False) for s in SEEDS}
    multi = seeds.prepare_multi(tmp_path / "dask", SEEDS, plant="jsbsim", settings=tiny)
    done = seeds.execute_multi(multi, client, split="stages", progress=False)
    for s in SEEDS:
        run = done.runs[s]
        assert run.plant == "jsbsim" and run.twin is not None and run.twin.plant == "linear"
        _same_run(run, one[s])
        _same_run(run.twin, one[s].twin)
        assert (run.run_dir / "train_fly.csv").read_bytes() == (one[s].run_dir / "train_fly.csv").read_bytes()
    # the multi-seed report: the table over the seeds, its mean from the seeds' own tables
    rows = _csv(multi.run_dir / "train_fly.csv")
    for trained in ("linear", "jsbsim"):
        per = [float(r["tuning_on_jsbsim"]) for s in SEEDS for r in _csv(one[s].run_dir / "train_fly.csv")
               if r["trained_on"] == trained]
        mean = [r for r in rows if r["stat"] == "mean" and r["trained_on"] == trained]
        assert len(mean) == 1 and float(mean[0]["tuning_on_jsbsim"]) == pytest.approx(np.mean(per), rel=1e-12)
    assert "Trained on linear / JSBSim x flown on linear / JSBSim" in (multi.run_dir / "report.md").read_text()


# -- the CLI ----------------------------------------------------------------------------------

def test_cli_runs_seeds_and_reports_a_complete_run(client, tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(paper, "load_settings", lambda quick=False: TINY)

    @contextmanager
    def shared(scheduler=None, workers=None, n_tasks=1):
        yield client  # this module's cluster, not a new one

    monkeypatch.setattr(seeds, "dask_client", shared)
    assert main(["paper", "--seeds", "1", "--no-progress", "--no-jsbsim", "--out", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    report = Path(out.strip().splitlines()[-1])
    assert report.name == "report.md" and "over 1 seed:" in report.read_text()
    assert "seed 0 finished" in err
    run_id = report.parent.name
    assert main(["paper", "--out", str(tmp_path), "--resume", run_id]) == 0
    assert "is complete" in capsys.readouterr().err
    assert main(["paper", "--out", str(tmp_path), "--resume", run_id, "--seeds", "0-2"]) == 2
    assert "keeps the run's own seeds" in capsys.readouterr().err
    # --json: the multi-seed run's files and each seed's summary, nothing else on stdout
    assert main(["paper", "--out", str(tmp_path), "--resume", run_id, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["run_id"] == run_id and doc["seeds"] == [0] and doc["files"]["report"] == str(report)
    seed0 = doc["seed_runs"]["0"]
    assert seed0["complete"] and {s["name"] for s in seed0["stages"]} == {n for n, *_ in paper.training_stages(TINY)}


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def _silent_tcp_server():
    """A loopback TCP server that accepts connections and never answers (as an HTTP server does
    to a Dask handshake): yields its port."""
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns = []

    def serve():
        while True:
            try:
                conns.append(srv.accept()[0])
            except OSError:
                return

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield srv.getsockname()[1]
    finally:
        srv.close()
        for c in conns:
            c.close()


@pytest.mark.parametrize("argv, needle", [
    (["--seeds", "0-x"], "--seeds '0-x'"),
    (["--seeds", "2,2"], "--seeds '2,2'"),
    (["--seeds", "3", "--seed", "1"], "exclude each other"),
    (["--seeds", "3", "--scheduler", "localhost"], "tcp://HOST:PORT"),
    (["--seeds", "3", "--scheduler", "tcp://127.0.0.1:8786", "--workers", "2"], "has its own"),
    (["--seeds", "3", "--workers", "0"], "--workers"),
    (["--workers", "2"], "needs --seeds"),
    (["--scheduler", "tcp://127.0.0.1:8786"], "needs --seeds"),
    (["--parallel", "seeds"], "needs --seeds"),
    (["--parallel", "stages", "--train-plant", "moon"], "argument --train-plant/--plant: invalid choice: 'moon'"),
    (["--parallel", "stages", "--train-plant", "jsbsim", "--no-jsbsim"], "validated on linear and jsbsim"),
    (["--seeds", "2", "--train-plant", "jsbsim", "--no-jsbsim"], "validated on linear and jsbsim"),
    (["--parallel", "stages", "--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler"),
    (["--seeds", "2", "--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the Dask scheduler"),
    # issue 25 item 8: other schemes were 50-line tracebacks; a server that is no scheduler hung
    (["--seeds", "2", "--scheduler", "tls://127.0.0.1:8786"], "tcp://HOST:PORT"),
    (["--seeds", "2", "--scheduler", "inproc://host:1"], "tcp://HOST:PORT"),
    (["--seeds", "2", "--scheduler", "tcp://127.0.0.1:{http}"], "no Dask handshake"),
])
def test_cli_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.setattr(seeds, "CONNECT_TIMEOUT_S", 0.5)
    with _silent_tcp_server() as http:
        argv = [a.format(port=_closed_port(), http=http) for a in argv]
        assert main(["paper", *argv, "--out", str(tmp_path / "out")]) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if line]
    assert len(err) == 1 and needle in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_tables_over_seeds_are_the_one_seed_tables():
    """One list of tables: each seed's own CSVs and the report over seeds combine the same ones."""
    from f16rl.experiments.paper.tables import TABLE_NAMES

    assert tuple(M.KEYS) == TABLE_NAMES


def test_a_task_that_always_fails_is_tried_twice_then_reported_not_resubmitted_for_ever(tmp_path,
                                                                                         tiny_paper_settings):
    """Issue 25 item 2: a failed task was resubmitted at once, without end (337 713 lines in
    120 s with a relative --out on an external cluster). Now: once more, then one line."""
    from f16rl.experiments.paper import protocol as paper
    from f16rl.experiments.paper import seeds as S

    class Failed:
        def __init__(self):
            self.callbacks = []

        def done(self):
            return True

        def result(self):
            raise FileNotFoundError(2, "No such file or directory", "relative/out/progress.log")

        def add_done_callback(self, fn):
            fn(self)

    class Client:
        submitted = 0

        def submit(self, *args, **kwargs):
            Client.submitted += 1
            return Failed()

    run = paper.prepare_run(tmp_path, seed=0, settings=tiny_paper_settings)
    out = io.StringIO()
    engine = S._Engine(Client(), {0: run}, "seeds", tmp_path / "stop", S._Progress(False, stream=out), None)
    engine.run()
    assert Client.submitted == S.MAX_TASK_FAILURES == 2
    assert len(engine.failed) == 1 and "FileNotFoundError" in engine.failed[0]
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and "trying it once more" in lines[0] and "not tried again" in lines[1]


# -- the two-phase study over seeds (f16rl adapt --seeds) -------------------------------------------

def test_the_two_phase_study_over_seeds_is_the_same_on_dask_as_in_one_process(client, tmp_path):
    """Each seed's controller of a multi-seed run keeps learning online on JSBSim (scenario
    to-jsbsim) as one Dask task; the numbers equal the same studies run in this process, and
    the report over the seeds reads them."""
    from f16rl.experiments.adapt import seeds as AS
    from f16rl.experiments.adapt import study

    multi = seeds.prepare_multi(tmp_path / "paper", SEEDS, settings=TINY)
    seeds.execute_multi(multi, client, progress=False)
    st = study.AdaptSettings(max_samples=12_000, fresh_max_samples=0, round_samples=12_000, layers=("q_delta_e",))
    doc = AS.run_seeds(multi.run_dir, SEEDS, "hrl", "to-jsbsim", None, st, tmp_path / "adapt", client)
    folders = AS.seed_folders(multi.run_dir, SEEDS)
    for row in doc["rows"][:1]:  # (one seed again in this process: JSBSim's flights are most of the time)
        k = row["seed"]
        here = AS.adapt_seed(str(folders[k]), "hrl", "to-jsbsim", None, {**_settings_dict(st), "seed": k},
                             str(tmp_path / f"here{k}"))
        assert (row["heldout_right_after"], row["heldout_final"], row["tuning_final"], row["samples_online"]) == \
            (here["heldout_right_after"], here["heldout_final"], here["score_final"], here["samples_online"])
        assert here["after"]["plant"] == "jsbsim" and here["before"]["plant"] == "linear"
        assert row["steps_online"] == here["steps_online"] >= 12_000
    d = [r["heldout_final"] - r["heldout_right_after"] for r in doc["rows"]]
    assert doc["heldout_change"]["mean"] == pytest.approx(np.mean(d))
    report = (tmp_path / "adapt" / AS.REPORT_FILE).read_text()
    assert "Held-out change by online learning" in report and "re-designed cascade (held-out)" in report
    with pytest.raises(ConfigError, match="multi-seed"):
        AS.seed_folders(folders[SEEDS[0]], SEEDS)
    with pytest.raises(ConfigError, match="no seed 99"):
        AS.seed_folders(multi.run_dir, (99,))


def _settings_dict(st) -> dict:
    from dataclasses import asdict

    return {k: v for k, v in asdict(st).items() if k != "seed"}
