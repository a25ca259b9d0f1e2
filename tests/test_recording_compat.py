"""Logs of the previous format (2.1, tests/data/format-2.1.mcap, written by f16rl before format 3)
still read, replay bit for bit, pass the policy check, recover and describe, through the API and
the command line."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from f16rl.cli import main
from f16rl.recording import open_log, recover
from f16rl.replay import check_policy, replay_episode

from conftest import assert_replays

FIXTURE = Path(__file__).parent / "data" / "format-2.1.mcap"


@pytest.fixture
def old_log(tmp_path) -> Path:
    dst = tmp_path / "old" / "run.mcap"
    dst.parent.mkdir()
    shutil.copy(FIXTURE, dst)
    return dst


def test_format_2_log_reads_with_its_old_topics_and_series_columns_renamed():
    log = open_log(FIXTURE)
    assert log.run["format_version"] == "2.1" and log.log_time_origin_ns == 0
    assert log.counts() == {("demo/h_gamma", "training"): 2, ("demo/h_gamma", "evaluation"): 1,
                            ("demo/h_gamma", "validation"): 1}
    assert log.topic_roles["/episode"] == "episode" and log.series_topics == ["/series/h_gamma_gamma_q_q_delta_e"]
    assert [e["kind"] for e in log.events] == ["stage_start", "stage_done"]
    ep = log.episode(2)
    # format 2's layer-named columns come back under format 3's names; episode and option dropped
    assert list(ep.series) == ["t", "h", "theta", "V", "alpha", "q", "gamma", "gamma_dot", "T", "delta_e", "h_ref",
                               "h_err", "gamma_ref", "gamma_err", "q_ref", "q_err", "delta_e_cmd", "reward"]
    assert ep.series["t"].shape == (ep.info["length"],)
    np.testing.assert_array_equal(ep.series["gamma_ref"], np.asarray(ep.context.action_values[0])[ep.replay.actions[0]])
    assert log.episode(0).series is None  # training: no series


def test_format_2_episodes_replay_bit_for_bit_and_the_policy_check_passes(recorder_blas):
    log = open_log(FIXTURE)
    for n in range(len(log.infos)):
        r = replay_episode(log, n)
        assert_replays(r, log, recorder_blas)
        if log.infos[n]["kind"] != "training":
            assert {k for k in r.checks if k.startswith("series.")} == {f"series.{c}" for c in log.episode(n).series}
    r = replay_episode(log, 2)
    assert check_policy(log, r) == log.infos[2]["length"]


def test_format_2_log_recovers_into_an_indexed_file_of_the_same_format(old_log, tmp_path, recorder_blas):
    out, n = recover(old_log, tmp_path / "fixed.mcap")
    assert n == 4
    log = open_log(out)
    assert log.run["format_version"] == "2.1" and log.recovered["episodes"] == "4"
    for k in range(n):
        assert_replays(replay_episode(log, k), log, recorder_blas)
    with open(out, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.chunk_indexes and all(ci.message_index_offsets for ci in summary.chunk_indexes)


def test_format_2_log_through_the_command_line(old_log, capsys, recorder_blas):
    assert main(["logs", "info", str(old_log)]) == 0
    out = capsys.readouterr().out
    assert "format     2.1" in out and "episodes   4 in 1 stage(s)" in out and "270 rows" in out
    if recorder_blas:
        assert main(["replay", str(old_log.parent), "--episode", "3"]) == 0
        assert "bitwise identical" in capsys.readouterr().out
    else:  # another BLAS's last bits: the replay says so, in one line
        assert main(["replay", str(old_log.parent), "--episode", "3"]) == 2
        err = capsys.readouterr().err
        assert "series column" in err and "the CPU that wrote it" in err and err.count("\n") == 1
    assert main(["logs", "recover", str(old_log)]) == 0
    assert open_log(old_log.with_name("run.recovered.mcap")).run["format_version"] == "2.1"
