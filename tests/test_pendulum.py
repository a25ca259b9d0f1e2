"""The pendulum study (thesis Part II chapter 5) on Gymnasium's own Pendulum-v1: the compiled
dynamics against the env, the seed sets, the PD controller's score stepped on the env itself,
the learners against a random policy, the option terminations, determinism, and the command
end to end with its log replayed bit for bit."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from f16rl.cli import main
from f16rl.errors import ConfigError, ReplayMismatch
from f16rl.experiments.pendulum import dynamics as D
from f16rl.experiments.pendulum import kernels as PK
from f16rl.experiments.pendulum import learners as L
from f16rl.experiments.pendulum.config import config_text, load_config, load_config_text
from f16rl.experiments.pendulum.env import make_env, seed_set, study_sets

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module")
def sets(cfg):
    return study_sets(cfg)


# -- the environment --------------------------------------------------------------------------

def test_compiled_dynamics_equal_pendulum_v1_step_for_step():
    """Every state, observation and reward within 1e-9 over whole 200-step episodes from many
    seeds, with torques beyond +-2 (the env's clip) and bang-bang runs that hit the +-8 rad/s clip."""
    env = make_env()
    rng = np.random.default_rng(12)
    worst = 0.0
    clipped = truncated = 0
    for seed in range(40):
        env.reset(seed=seed)
        th, w = env.unwrapped.state
        period = int(rng.integers(3, 40))
        for t in range(D.EPISODE_STEPS):
            u = rng.uniform(-3.0, 3.0) if seed % 2 else (2.5 if (t // period) % 2 == 0 else -2.5)
            obs, r, term, trunc, _ = env.step(np.array([u]))
            th, w, r2 = D.step(th, w, u)
            mine = np.array([math.cos(th), math.sin(th), w], dtype=np.float32)
            worst = max(worst, abs(r - r2), *np.abs(env.unwrapped.state - np.array([th, w])),
                        *np.abs(obs.astype(np.float64) - mine.astype(np.float64)))
            clipped += abs(w) == D.MAX_SPEED_RADS
            assert not term
        truncated += trunc  # the registry's time limit ends the episode at 200 steps
    assert worst <= 1e-9
    assert clipped > 50, "the velocity clip was not exercised"
    assert truncated == 40


def test_seed_sets_disjoint_lower_half_from_the_env(cfg, sets):
    (train_seeds, train_x0), (test_seeds, test_x0) = sets
    assert test_seeds.size == 200 == cfg.test_size and train_seeds.size == cfg.train_size
    assert np.intersect1d(train_seeds, test_seeds).size == 0
    for x0 in (train_x0, test_x0):
        a = np.array([D.angle_normalize(t) for t in x0[:, 0]])
        assert np.all(np.abs(a) > np.pi / 2)
    env = make_env()
    for s, x0 in zip(test_seeds[::20], test_x0[::20]):
        env.reset(seed=int(s))
        assert np.array_equal(env.unwrapped.state, x0)
    # an upper-half seed below the first test seed is skipped, not taken
    env.reset(seed=0)
    assert abs(D.angle_normalize(env.unwrapped.state[0])) < np.pi / 2 and 0 not in test_seeds
    bad = config_text().replace("train_first = 100_000", "train_first = 10")
    with pytest.raises(ConfigError, match="overlap"):
        study_sets(load_config_text(bad))


# -- PD control -------------------------------------------------------------------------------

def _thesis_pd(th: float, w: float) -> float:
    """Section 5.1 written out here (angle from upright): balance if |theta| < pi/4 or
    |thdot| > 5 (PD, P 10, D 2, clipped at 2 N m), else full torque along the velocity;
    thdot > 6 -> 0."""
    a = (th + math.pi) % (2 * math.pi) - math.pi
    if abs(a) < math.pi / 4 or abs(w) > 5.0:
        u = min(2.0, max(-2.0, -(10.0 * a + 2.0 * w)))
    else:
        u = 2.0 if w >= 0 else -2.0
    return 0.0 if w > 6.0 else u


def test_pd_test_set_score_reproduced_on_pendulum_v1(cfg, sets):
    (_, _), (test_seeds, test_x0) = sets
    env = make_env()
    totals = []
    for s in test_seeds:
        env.reset(seed=int(s))
        tot = 0.0
        for _ in range(D.EPISODE_STEPS):
            th, w = env.unwrapped.state
            _o, r, _te, _tr, _ = env.step(np.array([_thesis_pd(th, w)]))
            tot += r
        totals.append(tot)
    ours = L.pd_returns(cfg, test_x0)
    assert np.allclose(ours, totals, rtol=0, atol=1e-7)
    assert np.array_equal(ours, L.pd_returns(cfg, test_x0))  # deterministic
    assert -400 < np.mean(ours) < -150  # it swings up and balances (a failed PD scores ~ -1000)


# -- option terminations ----------------------------------------------------------------------

def _ends(rewards, max_steps=100, sign=1, peak=1) -> list[int]:
    out = np.zeros(len(rewards), dtype=np.int64)
    PK.decision_steps(np.asarray(rewards, dtype=np.float64), np.array([max_steps, sign, peak]), out)
    return np.flatnonzero(out).tolist()


def test_termination_slope_sign_change():
    # slopes (from t=1) +1 +1 +1 -1 -1: the sign changes at t = 4
    r = [-9.0, -8.0, -7.0, -6.0, -7.0, -8.0]
    assert _ends(r, peak=0) == [4]
    assert _ends(r, sign=0, peak=0) == []  # the condition off: nothing ends


def test_termination_slope_peak():
    # slopes +1 +2 +3 +2 +1 +0.5: always rising reward (no sign change), the slope peaks at t = 3
    r = [0.0, 1.0, 3.0, 6.0, 8.0, 9.0, 9.5]
    assert _ends(r, sign=0) == [4]
    assert _ends(r, peak=0) == []


def test_termination_max_steps_and_flat():
    r = np.arange(35, dtype=np.float64)  # constant slope: no sign change, no peak
    assert _ends(r, max_steps=10) == [9, 19, 29]
    assert _ends(r, max_steps=1, sign=0, peak=0) == list(range(35))  # flat RL: every step decides


def test_hrl_options_extend_over_steps(cfg, sets):
    """In an HRL flight options last 1 .. 10 steps and some last more than one (they extend)."""
    (_, pool), (_, test_x0) = sets
    m = L.Method("hrl", 4)
    r = L.train(cfg, m, 300, L.stream_key(1, 4, m, 0), pool, test_x0[:5], curve_points=1)
    f = L.greedy_flight(cfg, m, r.policy, test_x0[0])
    assert f.option_len.min() >= 1 and f.option_len.max() <= cfg.max_steps and (f.option_len > 1).any()
    assert r.updates < r.steps  # one update per option


# -- learners ---------------------------------------------------------------------------------

def _random_score(cfg, x0, seed=3) -> float:
    rng = np.random.default_rng(seed)
    tq = cfg.torques(4)
    tot = []
    for th, w in x0:
        s = 0.0
        for u in tq[rng.integers(0, 4, D.EPISODE_STEPS)]:
            th, w, r = D.step(th, w, float(u))
            s += r
        tot.append(s)
    return float(np.mean(tot))


@pytest.mark.parametrize("kind", ["flat", "hrl", "hybrid"])
def test_each_learner_beats_a_random_policy(cfg, sets, kind):
    (_, pool), (_, test_x0) = sets
    x0 = test_x0[:60]
    m = L.Method(kind, 4)
    r = L.train(cfg, m, 2500, L.stream_key(0, 4, m, 0), pool, x0, curve_points=1)
    rand = _random_score(cfg, x0)
    assert r.score > rand + 250, (kind, r.score, rand)


def test_same_seed_same_tables_other_seed_other(cfg, sets):
    (_, pool), (_, test_x0) = sets
    m = L.Method("hybrid", 4)
    a, b = (L.train(cfg, m, 200, L.stream_key(7, 4, m, 0), pool, test_x0[:3], curve_points=2) for _ in range(2))
    c = L.train(cfg, m, 200, L.stream_key(8, 4, m, 0), pool, test_x0[:3], curve_points=2)
    assert np.array_equal(a.q, b.q) and np.array_equal(a.train_returns, b.train_returns)
    assert not np.array_equal(a.q, c.q)
    # the core's training loop ran it: the final policy is the final greedy policy (Eq. 3) of its tables,
    # the kept one the evaluated policy the validation set selected (tests/test_pendulum_protocol.py)
    from f16rl.learning.learner import Learner, LearningLoop
    from f16rl.learning.problem import greedy_policy

    assert issubclass(L.PendulumLearner, LearningLoop) and L.PendulumLearner.learn is Learner.learn
    assert np.array_equal(a.final_policy, greedy_policy(a.q)) and [p.episodes for p in a.curve] == [100, 200]
    assert np.array_equal(a.policy, b.policy) and a.selected == b.selected


# -- the command end to end, and its log replayed ---------------------------------------------

def _tiny_config(tmp_path):
    text = (config_text().replace("test_size = 200", "test_size = 12").replace("train_size = 2000", "train_size = 40")
            .replace("quick_episode_fraction = 0.2", "quick_episode_fraction = 0.01")
            .replace("curve_points = 20", "curve_points = 3"))
    p = tmp_path / "tiny.toml"
    p.write_text(text)
    return p


def test_pendulum_quick_end_to_end_and_replay(tmp_path, capsys):
    out = tmp_path / "logs"
    assert main(["pendulum", "--quick", "--config", str(_tiny_config(tmp_path)), "--out", str(out),
                 "--no-progress"]) == 0
    (run_dir,) = out.iterdir()
    report = (run_dir / "report.md").read_text()
    assert "Table 5.3" in report and "Table 5.4" in report and "-389 +/- 73" in report
    rows = (run_dir / "table54.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[1].startswith("pd,")
    assert len((run_dir / "table53.csv").read_text().splitlines()) == 5
    for name in ("fig5_3_pd_trace.png", "fig5_5_flat_policy.png", "fig5_9_hybrid_policy.png", "learning_curves.png"):
        assert (run_dir / name).stat().st_size > 1000
    capsys.readouterr()
    # PD test episode 0, a training episode of the hybrid learner, a test episode of HRL
    from f16rl.experiments.pendulum.log import _find, replay_episode, replay_record

    log = run_dir / "run.mcap"
    # log order: PD's test set, then per run its training episodes and its test set; Fig. 5.4's run last
    end54 = 12 + sum(int(math.ceil(e * 0.01)) for e in (18750, 12500, 7500, 5000, 10000, 10000, 10000)) + 7 * 12
    n_total = end54 + int(math.ceil(31250 * 0.01)) + 12
    assert main(["replay", str(run_dir), "--episode", str(end54 - 13)]) == 0  # hybrid's last training episode
    assert "bitwise identical" in capsys.readouterr().out
    assert main(["replay", str(log), "--episode", "0"]) == 0
    assert main(["logs", "info", str(run_dir)]) == 0
    info = capsys.readouterr().out
    assert "f16rl pendulum log" in info and f"{n_total} episodes" in info and "status complete" in info
    assert main(["logs", "info", str(run_dir), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)  # stdout is the one JSON document
    assert doc["kind"] == "pendulum" and doc["status"] == "complete" and doc["episodes"] == n_total
    assert sum(g["episodes"] for g in doc["groups"]) == n_total
    r = replay_episode(log, end54 - 12 - 100 - 12)  # HRL's first test episode
    assert r.kind == "test" and r.method == "hrl" and r.policy_checked
    assert main(["replay", str(log), "--episode", str(n_total)]) == 2  # past the end: one line
    assert "no episode" in capsys.readouterr().err
    # a logged return one ulp off, or one logged option changed, no longer replays
    kind, meta, head, arrays = _find(log, end54 - 13)
    cfg = load_config_text(meta["config_toml"])
    assert replay_record(cfg, kind, head, arrays, end54 - 13).total == arrays["return"][-1]
    bad = dict(arrays, **{"return": arrays["return"].copy()})
    bad["return"][-1] = np.nextafter(bad["return"][-1], 0.0)
    with pytest.raises(ReplayMismatch, match="total reward"):
        replay_record(cfg, kind, head, bad, end54 - 13)
    bad = dict(arrays, action=arrays["action"].copy())
    bad["action"][-1, 0] = (bad["action"][-1, 0] + 1) % 5
    with pytest.raises(ReplayMismatch):
        replay_record(cfg, kind, head, bad, end54 - 13)
    # an option index past every torque and the PD option was clamped to the last torque and
    # passed (issue 25 item 18)
    bad = dict(arrays, action=arrays["action"].copy())
    bad["action"][-1, 3] = 200
    with pytest.raises(ReplayMismatch, match="neither one of the"):
        replay_record(cfg, kind, head, bad, end54 - 13)
    # a cut-off file (a killed run): the episodes before the cut still replay; after it one line, exit 2
    data = log.read_bytes()
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "run.mcap").write_bytes(data[: len(data) * 3 // 5])
    assert main(["replay", str(tmp_path / "bad"), "--episode", "20"]) == 0
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "bad"), "--episode", str(n_total - 1)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "killed run" in err
    # logs info and recover on pendulum logs, killed or intact (issue 25 item 9: "corrupt episode
    # record (not JSON)" and a raw RecordLengthLimitExceeded)
    assert main(["logs", "info", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "truncated" in err and "logs recover" in err
    for src, dst in ((tmp_path / "bad" / "run.mcap", tmp_path / "bad.rec.mcap"), (log, tmp_path / "whole.rec.mcap")):
        assert main(["logs", "recover", str(src), "-o", str(dst)]) == 0
        assert "recovered" in capsys.readouterr().out
        assert main(["logs", "info", str(dst), "--json"]) == 0
        doc = json.loads(capsys.readouterr().out)
        assert doc["kind"] == "pendulum" and 0 < doc["episodes"] <= n_total
        assert main(["replay", str(dst), "--episode", "20"]) == 0
        assert "bitwise identical" in capsys.readouterr().out
    assert doc["episodes"] == n_total  # the intact log loses nothing


@pytest.mark.parametrize("argv, needle", [
    (["--runs", "0"], "--runs: expected an integer in [1, 100], got 0"),
    (["--config", "/nonexistent/x.toml"], "/nonexistent/x.toml: cannot read pendulum config: no such file"),
    (["--seed", "-1"], "--seed: expected an integer in [0, 2**63 - 1], got -1"),
    (["--seed", str(2**63)], "--seed: expected an integer in [0, 2**63 - 1]"),
])
def test_bad_input_exit_2_nothing_written(tmp_path, capsys, argv, needle):
    out = tmp_path / "logs"
    assert main(["pendulum", "--out", str(out)] + argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists()


def test_bad_config_key_exit_2(tmp_path, capsys):
    p = tmp_path / "c.toml"
    p.write_text(config_text().replace("discount = 0.95", "discount = 0.95\ngamma = 1"))
    assert main(["pendulum", "--config", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "c.toml: [learning] gamma: unknown key; allowed: samples_per_pair" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_seed_set_refuses_empty():
    with warnings.catch_warnings(), pytest.raises(ConfigError):
        seed_set(0, 0)


# -- known answers (golden digests, as tests/test_golden.py keeps them for the F-16 side) ------

PENDULUM_GOLDEN = __import__("pathlib").Path(__file__).resolve().parent / "golden" / "pendulum.json"


def _golden_case(cfg, sets, kind: str) -> dict:
    import hashlib

    (_, pool), (_, test_x0) = sets
    m = L.Method(kind, 4)
    r = L.train(cfg, m, 300, L.stream_key(0, 4, m, 0), pool, test_x0[:20], curve_points=3)
    return {"q": hashlib.sha256(np.ascontiguousarray(r.q).tobytes()).hexdigest(),
            "returns": hashlib.sha256(np.ascontiguousarray(r.train_returns).tobytes()).hexdigest(),
            "score": r.score, "final_score": r.final_score, "selected": r.selected}


@pytest.mark.parametrize("kind", ["flat", "hrl", "hybrid"])
def test_known_answers(cfg, sets, kind):
    """A seeded 300-episode run of each learner: Q-table and training returns bit for bit as
    committed (a change of the core's compiled helpers that moves the pendulum's numbers shows
    here). Regenerate on purpose with F16RL_REGENERATE_GOLDEN=1 (prints old -> new)."""
    import json
    import os

    got = _golden_case(cfg, sets, kind)
    table = json.loads(PENDULUM_GOLDEN.read_text()) if PENDULUM_GOLDEN.exists() else {}
    if os.environ.get("F16RL_REGENERATE_GOLDEN"):
        print(f"{kind}: {table.get(kind)} -> {got}")
        table[kind] = got
        PENDULUM_GOLDEN.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
        return
    assert table.get(kind) == got
