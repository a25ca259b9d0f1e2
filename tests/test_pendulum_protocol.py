"""The pendulum study's protocol (issue 21 item 4), the F-16's: each run's policy is the evaluated
greedy policy with the best mean over a validation seed set disjoint from the training pool and the
test set, scored on the test set (which selects nothing); the final greedy policy's score is kept
beside it; the report shows both; the same seed gives the same study."""

from __future__ import annotations

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError
from f16rl.experiments.pendulum import dynamics as D
from f16rl.experiments.pendulum import learners as L
from f16rl.experiments.pendulum.config import config_text, load_config, load_config_text
from f16rl.experiments.pendulum.env import make_env, study_sets, validation_set
from f16rl.learning.problem import greedy_policy

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def cfg():
    return load_config()


def _edit(*pairs: tuple[str, str], text: str | None = None) -> str:
    text = config_text() if text is None else text
    for old, new in pairs:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def _tiny_text() -> str:
    """The packaged config scaled down: 12 test and 12 validation seeds, a hundredth of the
    episodes with --quick, 3 evaluation points per run, 2 PD test sets."""
    return _edit(("test_size = 200", "test_size = 12"), ("validation_size = 200", "validation_size = 12"),
                 ("train_size = 2000", "train_size = 40"),
                 ("quick_episode_fraction = 0.2", "quick_episode_fraction = 0.01"),
                 ("curve_points = 20", "curve_points = 3"), ("pd_test_sets = 25", "pd_test_sets = 2"))


# -- the validation set -------------------------------------------------------------------------

def test_validation_set_disjoint_from_training_and_test_sets(cfg):
    (train_seeds, _), (test_seeds, _) = study_sets(cfg)
    val_seeds, val_x0 = validation_set(cfg)
    assert val_seeds.size == cfg.validation_size == 200
    assert np.intersect1d(val_seeds, train_seeds).size == 0 and np.intersect1d(val_seeds, test_seeds).size == 0
    assert val_seeds[0] >= cfg.validation_first and np.all(np.diff(val_seeds) > 0)
    # the env's own initial states, lower half of the circle, like the test set's
    assert np.all(np.abs([D.angle_normalize(t) for t in val_x0[:, 0]]) > np.pi / 2)
    env = make_env()
    for s, x0 in zip(val_seeds[::25], val_x0[::25]):
        env.reset(seed=int(s))
        assert np.array_equal(env.unwrapped.state, x0)


@pytest.mark.parametrize("pair, needle", [
    (("validation_first = 50_000", "validation_first = 300"), "the validation seeds (300 .. "),
    (("validation_first = 50_000", "validation_first = 100_500"), "the training seeds (100000 .. "),
    (("validation_first = 50_000", "validation_first = 0"), "overlap the test seeds (0 .. 411)"),
])
def test_overlapping_validation_set_is_one_line_at_load(pair, needle):
    with pytest.raises(ConfigError) as exc:
        load_config_text(_edit(pair), "c.toml")
    msg = str(exc.value)
    assert msg.startswith("c.toml: [seeds] ") and needle in msg and "overlap" in msg and "\n" not in msg


def test_overlapping_validation_set_cli_exit_2_nothing_written(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text(_edit(("validation_first = 50_000", "validation_first = 0")))
    out = tmp_path / "o"
    assert main(["pendulum", "--config", str(p), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "overlap the test seeds" in err and err.count("\n") == 1 and not out.exists()


def test_validation_keys_are_required():
    text = _edit(("validation_size = 200", ""))
    with pytest.raises(ConfigError, match=r"\[seeds\] validation_size: missing"):
        load_config_text(text, "c.toml")


# -- the selected policy ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def trained(cfg):
    """A 300-episode flat run evaluated at 4 points (after 75, 150, 225, 300 episodes)."""
    (_, pool), (_, test_x0) = study_sets(cfg)
    _, val_x0 = validation_set(cfg)
    m = L.Method("flat", 4)
    r = L.train(cfg, m, 300, L.stream_key(0, 4, m, 0), pool, test_x0[:50], val_x0=val_x0, curve_points=4)
    return m, r, val_x0, test_x0[:50], pool


def test_selected_policy_is_the_best_on_the_validation_set(cfg, trained):
    m, r, val_x0, test_x0, _ = trained
    vals = np.array([p.validation_mean for p in r.curve])
    assert len(r.curve) == 4 and np.all(np.isfinite(vals))
    assert r.selected == int(np.argmax(vals))  # the best validation mean, the earliest of equals
    assert r.validation_score == vals.max()
    # this case selects an earlier policy than the final one: a rule keeping the latest fails here
    assert r.selected < len(r.curve) - 1 and r.selected_episodes == r.curve[r.selected].episodes
    # the kept policy flies the validation mean it was selected on, and its test score is the run's score
    assert L.greedy_returns(cfg, m, r.policy, val_x0).mean() == r.validation_score
    assert np.array_equal(L.greedy_returns(cfg, m, r.policy, test_x0), r.test_returns)
    assert r.score == r.curve[r.selected].test_mean and r.score == r.test_returns.mean()
    # the final policy: the greedy policy of the final tables, its test score kept beside
    assert np.array_equal(r.final_policy, greedy_policy(r.q)) and not np.array_equal(r.final_policy, r.policy)
    assert np.array_equal(L.greedy_returns(cfg, m, r.final_policy, test_x0), r.final_test_returns)
    assert r.final_score == r.curve[-1].test_mean != r.score


def test_the_test_set_selects_nothing(cfg, trained):
    """Another test set, same training and validation set: the same tables, validation means and
    selected policy (the test set only scores)."""
    m, r, val_x0, test_x0, pool = trained
    (_, _), (_, all_test) = study_sets(cfg)
    other = L.train(cfg, m, 300, L.stream_key(0, 4, m, 0), pool, all_test[150:160], val_x0=val_x0, curve_points=4)
    assert other.selected == r.selected and np.array_equal(other.policy, r.policy)
    assert [p.validation_mean for p in other.curve] == [p.validation_mean for p in r.curve]
    assert np.array_equal(other.q, r.q) and np.array_equal(other.train_returns, r.train_returns)


# -- the report and determinism ------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """`f16rl pendulum --quick` on the tiny config, twice with seed 3."""
    base = tmp_path_factory.mktemp("protocol")
    cfg_path = base / "tiny.toml"
    cfg_path.write_text(_tiny_text())
    dirs = []
    for k in range(2):
        out = base / f"logs{k}"
        assert main(["pendulum", "--quick", "--seed", "3", "--config", str(cfg_path), "--out", str(out),
                     "--no-progress", "--no-figures", "--no-log"]) == 0
        (d,) = out.iterdir()
        dirs.append(d)
    return dirs


def _csv(path) -> list[dict]:
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_report_has_both_columns(tiny_runs):
    d = tiny_runs[0]
    report = (d / "report.md").read_text()
    for table in ("## Table 5.3", "## Table 5.4"):
        head = report[report.index(table):].splitlines()[2]
        assert "| ours: selected |" in head and "| ours: final |" in head and "| thesis |" in head
        assert "| selected - thesis |" in head and "| final - thesis |" in head
    assert "validation set: 12 lower-half seeds (50000 .. " in report and "PD's mean is" in report
    runs = _csv(d / "runs.csv")
    t54 = _csv(d / "table54.csv")
    # the table's cells are the runs' scores: the selected policy's and the final one's
    for row in t54[1:]:
        mine = [r for r in runs if r["table"] == "5.4" and r["method"] == row["method"]]
        assert float(row["score_mean"]) == pytest.approx(np.mean([float(r["score"]) for r in mine]), abs=1e-9)
        assert float(row["final_mean"]) == pytest.approx(np.mean([float(r["final_score"]) for r in mine]), abs=1e-9)
        sel = f"{float(row['score_mean']):.0f} +/- {float(row['score_std']):.0f}"
        fin = f"{float(row['final_mean']):.0f} +/- {float(row['final_std']):.0f}"
        line = next(x for x in report.splitlines() if x.startswith(f"| {row['name']} |"))
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[6:9] == [sel, fin, f"{float(row['thesis_mean']):.0f} +/- {float(row['thesis_std']):.0f}"]
    pd = t54[0]
    assert pd["method"] == "pd" and pd["score_mean"] == pd["final_mean"]
    # every run's curve marks one selected point, the one with its best validation mean
    curves = _csv(d / "curves.csv")
    for r in runs:
        pts = [c for c in curves if (c["table"], c["method"], c["torque_bins"], c["run"])
               == (r["table"], r["method"], r["torque_bins"], r["run"])]
        (sel,) = [c for c in pts if c["selected"] == "1"]
        assert float(sel["validation_mean"]) == max(float(c["validation_mean"]) for c in pts)
        assert float(sel["test_mean"]) == float(r["score"]) and float(pts[-1]["test_mean"]) == float(r["final_score"])


def test_same_seed_same_study(tiny_runs):
    a, b = tiny_runs

    def untimed(rows: list[dict]) -> list[dict]:
        return [{k: v for k, v in row.items() if not k.startswith("training_s")} for row in rows]

    for name in ("table53.csv", "table54.csv", "runs.csv", "curves.csv"):
        assert untimed(_csv(a / name)) == untimed(_csv(b / name)), name


def test_same_seed_same_result_other_seed_other():
    from f16rl.experiments.pendulum.study import run_study

    tiny = load_config_text(_tiny_text())
    x, y = (run_study(tiny, 5, quick=True, progress=False) for _ in range(2))
    z = run_study(tiny, 6, quick=True, progress=False)
    for rx, ry in zip(x.results, y.results):
        assert np.array_equal(rx.policy, ry.policy) and np.array_equal(rx.final_policy, ry.final_policy)
        assert np.array_equal(rx.test_returns, ry.test_returns) and rx.selected == ry.selected
        assert [p.validation_mean for p in rx.curve] == [p.validation_mean for p in ry.curve]
    assert np.array_equal(x.pd_set_means, y.pd_set_means) and x.pd_set_means[0] == x.pd_returns.mean()
    assert any(not np.array_equal(rx.q, rz.q) for rx, rz in zip(x.results, z.results))


def test_a_log_config_from_before_the_validation_set_still_loads():
    """Pendulum logs keep the config text they ran with; those written before the validation set
    and PD's test sets lack their keys and must still replay (the keys change no episode)."""
    import re

    from f16rl.errors import ConfigError
    from f16rl.experiments.pendulum.config import (ADDED_KEYS, config_text, load_config_text,
                                                   load_logged_config_text)

    text = config_text(None)
    old = text
    for keys in ADDED_KEYS.values():
        for k in keys:
            old = re.sub(rf"(?m)^{k}\s*=.*$", "", old)
    assert old != text
    with pytest.raises(ConfigError, match="validation_first|pd_test_sets|missing"):
        load_config_text(old)
    assert load_logged_config_text(old) == load_config_text(text)
    # a key of the log's own is kept, not overwritten by the packaged value
    assert load_logged_config_text(text.replace("test_size = 200", "test_size = 150")).test_size == 150
