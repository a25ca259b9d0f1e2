"""The pendulum study's MCAP log (``logs/<run-id>/run.mcap``) and its bit-for-bit replay.

Written with the recording package's :class:`~f16rl.recording.mcapfile.LogWriter` (zstd
chunks with MessageIndex records, one chunk per flush, summary on close), with the F-16
logs' run metadata (package versions, git revision) and log times (the run's start plus
simulated time, episodes back to back). What an episode needs to be re-flown is logged;
the deterministic dynamics regenerate the rest:

* ``/pendulum/training``: one message per training chunk of a run: its first global
  episode number, the run (method, torques, stream key), and per episode the Pendulum-v1
  seed it started from, the epsilon it explored with, its total reward and the option
  index of every step (uint8);
* ``/pendulum/test``: one message per test-set evaluation (each run's final greedy policy,
  and the PD controller): per test seed its total reward and per-step option index (PD:
  1 where the balance PD is in control), and the greedy policy flown;
* ``/pendulum/episodes``: one ros1 float64 row per episode (:data:`EPISODE_COLUMNS`: episode,
  run, method, torques, test or training, seed, epsilon, total reward), which Foxglove
  decodes and plots (the learning curves over log time);
* ``/pendulum/test/series``: one ros1 float64 row per 50 ms step (:data:`SERIES_COLUMNS`: the
  episode and how it was flown, ``t``, the angle, its rate, the torque applied and the option)
  of the first :data:`SERIES_SEEDS` test episodes of every test-set evaluation, flown again
  from the logged policy (the PD controller: its law) when the evaluation is logged.

Every channel is in an encoding a viewer decodes (ros1). The messages of ``/pendulum/training``
and ``/pendulum/test`` (format pendulum-1.1) are ros1 messages of :data:`TRAINING_DEFINITION`
and :data:`TEST_DEFINITION`: ``u32 header length | JSON header`` (a ros1 string) and then each
array after its u32 element count (little-endian; the header's ``arrays`` lists their names,
dtypes and shapes, ``"layout": "ros1"``). Format pendulum-1.0 (still read) wrote the same header
with the arrays right after it, without counts, in an encoding of its own
(``f16rl.pendulum.columns``), which viewers do not decode. :func:`replay_episode` takes episode N's initial state
from ``Pendulum-v1.reset(seed)``, re-drives the compiled dynamics with the logged options
(the PD option's torque recomputed from the state, as the learner flew it) and requires the
logged total reward bit for bit; it also steps Pendulum-v1 itself with the same torques
(agreement within 1e-9) and, for a test episode, re-flies the logged greedy policy and
requires the same option at every step.
"""

from __future__ import annotations

import json
import os
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from f16rl.errors import LogError, ReplayMismatch
from f16rl.experiments.pendulum import kernels as PK
from f16rl.experiments.pendulum import learners as L
from f16rl.experiments.pendulum.config import PendulumConfig
from f16rl.experiments.pendulum.dynamics import DT_S, EPISODE_STEPS

METADATA = "f16rl.pendulum"
#: pendulum-1.1: every channel in ros1 (the training and test messages with ros1 array counts),
#: the test flights' per-step series; pendulum-1.0: first (custom encoding ``f16rl.pendulum.columns``)
FORMAT = "pendulum-1.1"
TOPIC_TRAINING = "/pendulum/training"
TOPIC_TEST = "/pendulum/test"
TOPIC_SERIES = "/pendulum/test/series"
#: format pendulum-1.0's message encoding of /pendulum/training and /pendulum/test
LEGACY_ENCODING = "f16rl.pendulum.columns"
ENCODING = "ros1"
#: the arrays of a message, in order, and their dtypes
TRAINING_ARRAYS = (("seed", "<i8"), ("epsilon", "<f8"), ("return", "<f8"), ("action", "u1"))
TEST_ARRAYS = (("seed", "<i8"), ("return", "<f8"), ("action", "u1"), ("policy", "<i8"))
_ROS1_TYPES = {"<i8": "int64", "<f8": "float64", "u1": "uint8"}
_ARRAY_NOTES = {"seed": "Pendulum-v1 reset seed per episode", "epsilon": "exploration share per episode",
                "return": "total reward per episode (Eq. 5.1 summed)",
                "action": "option index per step, episode after episode (n x 200; PD: 1 where the balance PD is "
                          "in control)",
                "policy": "the greedy policy flown (action per state bin; empty for PD)"}


def _definition(title: str, arrays) -> bytes:
    lines = [f"# {title}", "string header  # JSON: method, torques, table, run, episode_first, n, the arrays' "
             "names, dtypes and shapes"]
    lines += [f"{_ROS1_TYPES[dt]}[] {name}  # {_ARRAY_NOTES[name]}" for name, dt in arrays]
    return "\n".join(lines).encode()


TRAINING_DEFINITION = _definition("a chunk of one pendulum training run's episodes (f16rl pendulum)", TRAINING_ARRAYS)
TEST_DEFINITION = _definition("one test-set evaluation (a run's final greedy policy, or PD)", TEST_ARRAYS)
#: per-step series of test flights: rows of these columns (ros1 float64 fields)
SERIES_COLUMNS = ("episode", "seed", "method", "torques", "run", "t", "theta", "thdot", "torque", "option")
_SERIES_NOTES = {
    "episode": "global episode number in the log (f16rl replay --episode) [-]", "seed": "Pendulum-v1 reset seed [-]",
    "method": "0 PD, 1 flat RL, 2 HRL, 3 hybrid HRL [-]", "torques": "torque options (PD: 0) [-]",
    "run": "run of the learner (PD: -1) [-]", "t": "time since the episode's start [s]",
    "theta": "angle, Gymnasium's (0 upright) [rad]", "thdot": "angular rate [rad/s]",
    "torque": "torque applied [N m]", "option": "option chosen (PD: 1 balance, 0 swing-up) [-]"}
#: test episodes per test-set evaluation with a per-step series (the first ones: the same seeds for
#: every learner and PD, so a viewer compares them)
SERIES_SEEDS = 10
#: log time between episode starts: 200 steps of 50 ms and a 1 s gap
EPISODE_NS = int(round(EPISODE_STEPS * DT_S * 1e9)) + 1_000_000_000
_HEAD = struct.Struct("<I")
TOPIC_EPISODES = "/pendulum/episodes"
#: /pendulum/episodes columns (ros1 float64 fields) and what they hold
EPISODE_COLUMNS = ("episode", "table", "method", "torques", "run", "test", "seed", "epsilon", "total_reward")
_COLUMN_NOTES = {
    "episode": "global episode number in the log (f16rl replay --episode)",
    "table": "3: Table 5.3, 4: Table 5.4, 5: Fig. 5.4's run, 0: PD's test set",
    "method": "0 PD, 1 flat RL, 2 HRL, 3 hybrid HRL", "torques": "torque options (PD: 0)",
    "run": "run of the learner (PD: -1)", "test": "1 test-set episode of the final greedy policy, 0 training",
    "seed": "Pendulum-v1 reset seed", "epsilon": "exploration share 1 - greediness (test: 0)",
    "total_reward": "sum of Eq. 5.1 over the 200 steps"}
_METHOD_CODE = {"pd": 0, "flat": 1, "hrl": 2, "hybrid": 3}


def _pack(header: dict, arrays: list[tuple[str, np.ndarray]], layout=TRAINING_ARRAYS) -> bytes:
    """A ros1 message of ``layout`` (TRAINING_ARRAYS, TEST_ARRAYS): the JSON header, then every
    array of ``layout`` in its dtype after its element count (one ``arrays`` leaves out: empty,
    and not listed in the header)."""
    given = dict(arrays)
    cast = [(n, np.ascontiguousarray(given[n], dtype=dt)) for n, dt in layout if n in given]
    header = {**header, "layout": "ros1", "arrays": [[n, a.dtype.str, list(a.shape)] for n, a in cast]}
    h = json.dumps(header, separators=(",", ":")).encode()
    out = [_HEAD.pack(len(h)), h]
    for name, _dt in layout:
        a = dict(cast).get(name)
        out += [_HEAD.pack(0)] if a is None else [_HEAD.pack(a.size), a.tobytes()]
    return b"".join(out)


def _unpack(data: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, arrays) of a training or test message, of either format (module docstring)."""
    (n,) = _HEAD.unpack_from(data)
    header = json.loads(data[4:4 + n])
    off = 4 + n
    ros1 = header.get("layout") == "ros1"
    arrays = {}
    for name, dt, shape in header["arrays"]:
        dtype = np.dtype(dt)
        count = int(np.prod(shape))
        if ros1:
            (got,) = _HEAD.unpack_from(data, off)
            if got != count:
                raise LogError(f"pendulum record: array {name} has {got} elements, its header says {count}")
            off += _HEAD.size
        arrays[name] = np.frombuffer(data, dtype=dtype, count=count, offset=off).reshape(shape)
        off += count * dtype.itemsize
    return header, arrays


def _method_header(m: L.Method) -> dict:
    return {"method": m.kind, "torques": m.n_torques}


class PendulumLog:
    """Context manager writing one study's log; the study calls :meth:`training_run` and
    :meth:`test_set` (see :func:`f16rl.experiments.pendulum.study.run_study`)."""

    def __init__(self, path: str | os.PathLike, cfg: PendulumConfig, run_meta: dict, config_toml: str) -> None:
        from f16rl.recording.mcapfile import LogWriter
        from f16rl.recording.recorder import git_revision, package_versions

        self.path = Path(path)
        self.cfg = cfg
        self._file = open(self.path, "wb")
        self._w = LogWriter(self._file, profile="", library=f"f16rl {package_versions()['f16rl']}")
        self._origin = time.time_ns() // 1_000_000 * 1_000_000
        self._episode = 0
        self._closed = False
        meta = {"format": FORMAT, "log_time_origin_ns": str(self._origin), "git_revision": git_revision(),
                "package_versions": json.dumps(package_versions()), "config_toml": config_toml}
        meta.update({k: v if isinstance(v, str) else json.dumps(v) for k, v in run_meta.items()})
        self._w.add_metadata(METADATA, meta)
        from f16rl.recording import schemas as S

        sid = self._w.register_schema("f16rl/PendulumTraining", S.SCHEMA_ENCODING_ROS1, TRAINING_DEFINITION)
        self._ch_train = self._w.register_channel(TOPIC_TRAINING, ENCODING, sid)
        sid = self._w.register_schema("f16rl/PendulumTest", S.SCHEMA_ENCODING_ROS1, TEST_DEFINITION)
        self._ch_test = self._w.register_channel(TOPIC_TEST, ENCODING, sid)
        rid = self._w.register_schema("f16rl.experiments.pendulum.Episode", S.SCHEMA_ENCODING_ROS1, S.series_definition(
            EPISODE_COLUMNS, _COLUMN_NOTES, "one pendulum episode (f16rl pendulum)"))
        self._ch_rows = self._w.register_channel(TOPIC_EPISODES, S.ENCODING_ROS1, rid)
        qid = self._w.register_schema("f16rl/PendulumSeries", S.SCHEMA_ENCODING_ROS1, S.series_definition(
            SERIES_COLUMNS, _SERIES_NOTES, f"one 50 ms step of a pendulum test flight (f16rl pendulum): the first "
            f"{SERIES_SEEDS} test episodes of every test-set evaluation"))
        self._ch_series = self._w.register_channel(TOPIC_SERIES, S.ENCODING_ROS1, qid, {
            "units": json.dumps({c: n.rsplit("[", 1)[1].rstrip("]") for c, n in _SERIES_NOTES.items()}),
            "dt_s": repr(float(DT_S))})
        self._w.flush()

    def __enter__(self) -> "PendulumLog":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close("complete" if exc_type is None else f"stopped: {exc_type.__name__}")

    def close(self, status: str = "complete") -> None:
        if self._closed:
            return
        self._w.add_metadata(METADATA + ".end", {"status": status, "episodes": str(self._episode)})
        self._w.finish()
        self._file.close()
        self._closed = True

    @property
    def episodes(self) -> int:
        return self._episode

    def _add(self, ch: int, header: dict, arrays, n: int, series: list | None = None) -> None:
        """One training chunk or test set (``series``: per-step rows of its first episodes)."""
        header = {**header, "episode_first": self._episode, "n": n}
        ep = self._episode + np.arange(n)
        times = self._origin + ep * EPISODE_NS
        layout = TEST_ARRAYS if ch == self._ch_test else TRAINING_ARRAYS
        self._w.add_messages([(ch, int(times[0]), _pack(header, arrays, layout))])
        a = dict(arrays)
        rows = np.zeros((n, len(EPISODE_COLUMNS)))
        rows[:, 0] = ep
        rows[:, 1] = header.get("table", 0)
        rows[:, 2] = _METHOD_CODE[header["method"]]
        rows[:, 3] = header.get("torques", 0)
        rows[:, 4] = header["run"]
        rows[:, 5] = 1.0 if ch == self._ch_test else 0.0
        rows[:, 6] = a["seed"]
        rows[:, 7] = a["epsilon"] if "epsilon" in a else 0.0
        rows[:, 8] = a["return"]
        # in log-time order: each episode's row, then its series' rows (within its EPISODE_NS)
        k = len(series or ())
        for i in range(k):
            self._w.add_rows(self._ch_rows, times[i:i + 1], rows[i:i + 1])
            table = series[i]
            table[:, 0] = ep[i]
            self._w.add_rows(self._ch_series, times[i] + np.arange(table.shape[0], dtype=np.int64) *
                             int(round(DT_S * 1e9)), table)
        if k < n:
            self._w.add_rows(self._ch_rows, times[k:], rows[k:])
        self._w.flush()
        self._episode += n

    def training_run(self, job, key, train_seeds: np.ndarray):
        """The chunk callback of one training run (``job``: f16rl.experiments.pendulum.study.Job)."""
        head = {**_method_header(job.method), "table": job.table, "run": job.run, "stream_key": str(int(key)),
                "episodes_of_run": job.episodes}

        def on_chunk(c: L.EpisodeChunk) -> None:
            n = int(c.returns.size)
            self._add(self._ch_train, {**head, "run_episode_first": c.first},
                      [("seed", train_seeds[c.pool_index]), ("epsilon", c.epsilon), ("return", c.returns.copy()),
                       ("action", c.actions)], n)
        return on_chunk

    def test_set(self, kind: str, run: int, job, seeds, x0, returns, policy, actions=None) -> None:
        """Every test episode of one evaluation (a run's final greedy policy, or PD)."""
        head = {"method": kind, "run": run, "torques": 0 if job is None else job.method.n_torques,
                "table": 0 if job is None else job.table}
        n = int(np.asarray(seeds).size)
        if actions is None:
            actions = _test_actions(self.cfg, head, policy, x0)
        arrays = [("seed", np.asarray(seeds, dtype=np.int64)), ("return", np.asarray(returns, dtype=np.float64)),
                  ("action", actions.astype(np.uint8))]
        if policy is not None:
            arrays.append(("policy", np.asarray(policy, dtype=np.int64)))
        series = _test_series(self.cfg, head, policy, np.asarray(seeds), x0, min(n, SERIES_SEEDS))
        self._add(self._ch_test, head, arrays, n, series)


def _test_series(cfg: PendulumConfig, head: dict, policy, seeds: np.ndarray, x0, k: int) -> list[np.ndarray]:
    """The per-step rows (SERIES_COLUMNS, episode left 0) of the first ``k`` test episodes, flown
    again as the test set flew them (the greedy policy's kernel flight, or the PD controller)."""
    out = []
    method = head["method"]
    code = _METHOD_CODE[method]
    for i in range(k):
        if method == "pd":
            f = L.pd_flight(cfg, x0[i])
        else:
            f = L.greedy_flight(cfg, L.Method(method, head["torques"]), policy, x0[i])
        rows = np.zeros((EPISODE_STEPS, len(SERIES_COLUMNS)))
        rows[:, 1] = seeds[i]
        rows[:, 2] = code
        rows[:, 3] = head.get("torques", 0)
        rows[:, 4] = head["run"]
        rows[:, 5] = np.arange(EPISODE_STEPS) * DT_S
        rows[:, 6] = f.theta[:EPISODE_STEPS]
        rows[:, 7] = f.thdot[:EPISODE_STEPS]
        rows[:, 8] = f.torque[:EPISODE_STEPS]
        rows[:, 9] = f.action[:EPISODE_STEPS]
        out.append(rows)
    return out


def _test_actions(cfg: PendulumConfig, head: dict, policy, x0) -> np.ndarray:
    """The option (PD: balance mode) of every step of every test episode, flown again."""
    n = x0.shape[0]
    if head["method"] == "pd":
        out = np.zeros((n, EPISODE_STEPS), dtype=np.uint8)
        for i in range(n):
            out[i] = L.pd_flight(cfg, x0[i]).action
        return out
    acts = np.zeros((n, EPISODE_STEPS), dtype=np.int64)
    L.greedy_returns(cfg, L.Method(head["method"], head["torques"]), policy, x0, acts)
    return acts.astype(np.uint8)


# -- reading and replay -------------------------------------------------------------------

def _log_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "run.mcap"
    if not p.is_file():
        raise LogError(f"no such log: {p}")
    return p


def is_pendulum_log(path: str | os.PathLike) -> bool:
    """The file (or folder's run.mcap) is an MCAP log of ``f16rl pendulum``: its first
    metadata record (written right after the header) is the study's, read as a stream so that a
    killed run's log without a summary is recognised too."""
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    try:
        p = _log_path(path)
        with open(p, "rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                return False
            f.seek(0)
            for i, rec in enumerate(StreamReader(f).records):
                if isinstance(rec, Metadata):
                    return rec.name == METADATA
                if i > 8:
                    return False
    except Exception:  # noqa: BLE001 - any unreadable file is simply not ours; the F-16 reader explains
        return False
    return False


def summary(path: str | os.PathLike) -> dict:
    """What ``f16rl logs info`` shows of a pendulum log, as a JSON-ready dict (``--json``)."""
    from collections import Counter

    from mcap.reader import make_reader

    p = _log_path(path)
    counts: Counter = Counter()
    try:
        with open(p, "rb") as f:
            r = make_reader(f)
            metas = {m.name: m.metadata for m in r.iter_metadata()}
            for _s, ch, msg in r.iter_messages(topics=[TOPIC_TRAINING, TOPIC_TEST]):
                (hl,) = _HEAD.unpack_from(msg.data)
                h = json.loads(msg.data[4:4 + hl])
                counts[(ch.topic, int(h.get("table", 0)), h["method"], int(h["torques"]))] += h["n"]
    except Exception as exc:  # noqa: BLE001 - a damaged file: one line
        from f16rl.recording.reader import cut_short

        if cut_short(p):  # a killed run's log ends without MCAP's closing magic (issue 25 item 9)
            raise LogError(f"{p} is truncated (killed run?): salvage it with `f16rl logs recover {p}`") from None
        raise LogError(f"{p} cannot be read as a pendulum log ({type(exc).__name__}: {exc})") from None
    run = metas.get(METADATA, {})
    end = metas.get(METADATA + ".end", {"status": "no end record (killed run?)"})
    return {"log": str(p), "kind": "pendulum", "format": run.get("format"), "run_id": run.get("run_id"),
            "seed": run.get("seed"), "status": end.get("status"), "episodes": sum(counts.values()),
            "groups": [{"topic": topic, "table": table or None, "method": method, "torques": torques,
                        "episodes": n} for (topic, table, method, torques), n in sorted(counts.items())]}


def describe(path: str | os.PathLike) -> str:
    """``f16rl logs info`` of a pendulum log: run, episodes per topic and learner, status."""
    d = summary(path)
    lines = [f"{d['log']}: f16rl pendulum log ({d['format'] or '?'}), run {d['run_id'] or '?'}, seed "
             f"{'?' if d['seed'] is None else d['seed']}, status {d['status']}, {d['episodes']} episodes"]
    for g in d["groups"]:
        t = f"table 5.{g['table']}" if g["table"] else "test set"
        what = g["method"] + (f" {g['torques']} torques" if g["method"] != "pd" else "")
        lines.append(f"  {g['topic']:20s} {t:10s} {what:20s} {g['episodes']:8d} episodes")
    return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class PendulumReplay:
    episode: int
    kind: str  # "training" or "test"
    method: str
    torques: int
    run: int
    seed: int
    total: float
    max_gym_difference: float
    policy_checked: bool
    theta: np.ndarray
    thdot: np.ndarray
    torque: np.ndarray


def _find(p: Path, n: int) -> tuple[str, dict, dict, dict]:
    from mcap.reader import make_reader

    try:
        with open(p, "rb") as f:
            r = make_reader(f)
            meta = next((m.metadata for m in r.iter_metadata() if m.name == METADATA), None)
            if meta is None:
                raise LogError(f"{p} is not a pendulum log (no {METADATA} metadata)")
            # episode n's message is the last one logged at or before n's log time: read from the
            # chunk that starts there on (the summary's chunk index), not the whole file
            t_n = int(meta.get("log_time_origin_ns", 0)) + n * EPISODE_NS
            summary = r.get_summary()
            starts = [c.message_start_time for c in (summary.chunk_indexes if summary else [])
                      if c.message_start_time <= t_n]
            t_lo = max(starts) if starts else None
            for _s, ch, msg in r.iter_messages(topics=[TOPIC_TRAINING, TOPIC_TEST], starting_at=t_lo):
                (hl,) = _HEAD.unpack_from(msg.data)
                head = json.loads(msg.data[4:4 + hl])
                if head["episode_first"] > n:
                    break
                if head["episode_first"] <= n < head["episode_first"] + head["n"]:
                    h, arrays = _unpack(msg.data)
                    return ("training" if ch.topic == TOPIC_TRAINING else "test"), meta, h, arrays
    except LogError:
        raise
    except Exception:  # noqa: BLE001 - no summary (a killed run) or damage: read it as a stream
        return _stream_find(p, n)
    raise LogError(f"{p} has no episode {n}")


def _stream_find(p: Path, n: int) -> tuple[str, dict, dict, dict]:
    """:func:`_find` on a log without a usable summary (a killed run, damaged bytes): the
    records in file order up to the first one that cannot be read (the writer flushes after
    every message, so every episode before a kill is there)."""
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    meta, topics, last = None, {}, -1
    problem = ""
    with open(p, "rb") as f:
        try:
            for rec in StreamReader(f).records:
                if isinstance(rec, Metadata) and rec.name == METADATA:
                    meta = rec.metadata
                elif isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message) and topics.get(rec.channel_id) in (TOPIC_TRAINING, TOPIC_TEST):
                    (hl,) = _HEAD.unpack_from(rec.data)
                    head = json.loads(rec.data[4:4 + hl])
                    last = max(last, head["episode_first"] + head["n"] - 1)
                    if meta is not None and head["episode_first"] <= n <= last:
                        h, arrays = _unpack(rec.data)
                        return ("training" if topics[rec.channel_id] == TOPIC_TRAINING else "test"), meta, h, arrays
        except Exception as exc:  # noqa: BLE001 - the end of what is readable
            problem = f"{type(exc).__name__}"
    if meta is None:
        raise LogError(f"{p} cannot be read as a pendulum log{f' ({problem})' if problem else ''}")
    cut = f"; the log ends ({problem or 'no summary'}) after episode {last}: a killed run?" if problem else ""
    raise LogError(f"{p} has no episode {n}{cut}")


def replay_episode(path: str | os.PathLike, n: int) -> PendulumReplay:
    """Re-fly episode ``n`` of a pendulum log (module docstring); ReplayMismatch if it differs."""
    from f16rl.experiments.pendulum.config import load_logged_config_text

    if n < 0:
        raise LogError(f"episode must be >= 0 (got {n})")
    kind, meta, head, arrays = _find(_log_path(path), int(n))
    # the logged config text: a log from before a key was added still replays (config.ADDED_KEYS)
    return replay_record(load_logged_config_text(meta["config_toml"]), kind, head, arrays, int(n))


def replay_record(cfg: PendulumConfig, kind: str, head: dict, arrays: dict, n: int) -> PendulumReplay:
    """:func:`replay_episode` on a decoded message (``kind``, header, arrays) holding episode n."""
    from f16rl.experiments.pendulum.env import initial_state, make_env

    i = int(n) - head["episode_first"]
    seed = int(arrays["seed"][i])
    acts = arrays["action"][i].astype(np.int64)
    env = make_env()
    x0 = initial_state(env, seed)
    method = head["method"]
    pd = cfg.pd_array()
    if method == "pd":
        # the switch controller is a function of the state: fly it again, its modes must match the log
        f = L.pd_flight(cfg, x0)
        if not np.array_equal(f.action, acts):
            raise ReplayMismatch(f"episode {n}: the PD controller's modes differ from the log")
        torques, pdm = f.torque, np.zeros(EPISODE_STEPS, dtype=np.bool_)
    else:
        m = L.Method(method, int(head["torques"]))
        tq = cfg.torques(m.n_torques)
        pdm = acts == m.pd_action
        bad = ~pdm & ((acts < 0) | (acts >= m.n_torques))
        if bad.any():  # an index no torque and no PD option has: a damaged or altered log
            t = int(np.flatnonzero(bad)[0])
            raise ReplayMismatch(f"episode {n}: action {int(acts[t])} at step {t} is neither one of the "
                                 f"{m.n_torques} torques nor the PD option")
        torques = np.where(pdm, 0.0, tq[np.minimum(acts, m.n_torques - 1)])
    th, w, rw = np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS + 1), np.zeros(EPISODE_STEPS)
    total = PK.replay_torques(float(x0[0]), float(x0[1]), np.ascontiguousarray(torques), pdm, pd, th, w, rw)
    logged = float(arrays["return"][i])
    if total != logged:
        raise ReplayMismatch(f"episode {n}: replayed total reward {total!r} != logged {logged!r}")
    # the same torques through Pendulum-v1 itself
    applied = torques.copy()
    if pdm.any():
        from f16rl.experiments.pendulum.pd import balance_torque

        for t in np.flatnonzero(pdm):
            applied[t] = balance_torque(th[t], w[t], cfg.p_gain, cfg.d_gain)
    env.reset(seed=seed)
    diff = 0.0
    for t in range(EPISODE_STEPS):
        _obs, r, _te, _tr, _ = env.step(np.array([applied[t]]))
        s = env.unwrapped.state
        diff = max(diff, abs(r - rw[t]), abs(s[0] - th[t + 1]), abs(s[1] - w[t + 1]))
    env.close()
    if diff > 1e-9:
        raise ReplayMismatch(f"episode {n}: Pendulum-v1 differs from the compiled replay by {diff:.3g}")
    checked = False
    if kind == "test" and "policy" in arrays:
        f = L.greedy_flight(cfg, m, arrays["policy"], x0)
        if not np.array_equal(f.action, acts) or f.total != logged:
            raise ReplayMismatch(f"episode {n}: the logged greedy policy re-flown makes other decisions")
        checked = True
    return PendulumReplay(int(n), kind, method, int(head["torques"]), int(head["run"]), seed, total, diff, checked,
                          th, w, applied)


def recover_log(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> str:
    """``f16rl logs recover`` for a pendulum log: every complete record of ``src`` (killed or
    damaged) copied into a valid, indexed file ``dst`` (default ``<name>.recovered.mcap``
    beside it); the episodes of every complete batch replay from it. Returns the one line
    the CLI prints; LogError (one line) if nothing of the study is in the file."""
    from mcap.records import Attachment, Channel, Message, Metadata, Schema
    from mcap.writer import CompressionType, Writer

    from f16rl.fileio import NotARegularFile, check_target, replace_into
    from f16rl.recording.reader import Damaged, iter_records

    p = _log_path(src)
    out = Path(dst) if dst is not None else p.with_name(p.name[: -len(".mcap")] + ".recovered.mcap"
                                                          if p.name.endswith(".mcap") else p.name + ".recovered.mcap")
    if out.resolve() == p.resolve():
        raise LogError("recover needs an output file other than its input")
    try:
        check_target(out)
    except NotARegularFile as exc:
        raise LogError(str(exc)) from None
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    topics: dict[int, str] = {}
    episodes = damaged = 0
    truncated = study = False
    tmp = out.with_name(f".{out.name}.tmp")
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="", library="f16rl logs recover")
            for rec in iter_records(p, allow_truncated=True):
                if rec is None:
                    truncated = True
                    break
                if isinstance(rec, Damaged):
                    damaged += 1
                elif isinstance(rec, Schema) and rec.id not in schemas:
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel) and rec.id not in channels:
                    channels[rec.id] = w.register_channel(rec.topic, rec.message_encoding,
                                                          schemas.get(rec.schema_id, 0), dict(rec.metadata))
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    if topics[rec.channel_id] in (TOPIC_TRAINING, TOPIC_TEST):
                        (hl,) = _HEAD.unpack_from(rec.data)
                        episodes += int(json.loads(rec.data[4:4 + hl])["n"])
                    w.add_message(channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence)
                elif isinstance(rec, Metadata):
                    study |= rec.name == METADATA
                    w.add_metadata(rec.name, dict(rec.metadata))
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
            w.add_metadata("f16rl.recovered", {"source": str(p), "episodes": str(episodes),
                                               "source_truncated": str(truncated).lower()})
            w.finish()
        if not study:
            raise LogError(f"{p} holds no pendulum study record to recover")
        replace_into(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    text = f"recovered {episodes} episodes of complete batches into {out}"
    if damaged:
        text += f"; skipped {damaged} damaged record(s)"
    if truncated:
        text += "; the source was cut short (a killed run): the batch being written is lost"
    return text
