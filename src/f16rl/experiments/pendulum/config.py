"""The pendulum study's settings (data/pendulum.toml): a frozen dataclass, validated at load."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from f16rl import settings as S
from f16rl.errors import ConfigError
from f16rl.settings import Where
from f16rl.learning.discretise import Discretiser
from f16rl.experiments.pendulum.dynamics import ENV_ID, EPISODE_STEPS, MAX_SPEED_RADS, MAX_TORQUE_NM

#: section -> key -> what it must be (every key required; unknown keys and sections are refused)
_SCHEMA: dict[str, dict[str, S.Spec]] = {
    "environment": {"env_id": S.Str((ENV_ID,)),  # the study's environment
                    "episode_steps": S.Int(EPISODE_STEPS, EPISODE_STEPS)},  # Pendulum-v1's time limit
    "seeds": {"test_first": S.Int(0, 2**31), "test_size": S.Int(1, 100_000),
              "train_first": S.Int(0, 2**31), "train_size": S.Int(1, 100_000),
              "validation_first": S.Int(0, 2**31), "validation_size": S.Int(1, 100_000)},
    "learning": {"samples_per_pair": S.Int(1, 100_000), "discount": S.Num(0.0, 1.0, hi_open=True),
                 "alpha": S.Num(0.0, 1.0, lo_open=True), "greedy_start": S.Num(0.0, 1.0),
                 "greedy_end": S.Num(0.0, 1.0), "theta_bins": S.Int(1, 255, odd=True),
                 "thdot_bins": S.Int(1, 255, odd=True), "torque_bins": S.Int(2, 255)},
    "study": {"sweep_torque_bins": S.Ints(S.Int(2, 255), nonempty=True), "table54_episodes": S.Int(1, 10_000_000),
              "figure_torque_bins": S.Int(2, 255), "runs": S.Int(1, 100), "curve_points": S.Int(1, 1000),
              "quick_runs": S.Int(1, 100), "quick_episode_fraction": S.Num(0.0, 1.0, lo_open=True),
              "pd_test_sets": S.Int(1, 1000)},
    "options": {"max_steps": S.Int(1, EPISODE_STEPS), "slope_sign_change": S.Bool(), "slope_peak": S.Bool()},
    "pd": {"p_gain": S.Num(), "d_gain": S.Num(), "balance_angle": S.Num(), "balance_speed": S.Num(),
           "zero_torque_speed": S.Num()},
    "thesis": {"table53": S.TABLE, "table54": S.TABLE},
}
METHODS = ("pd", "flat", "hrl", "hybrid")
LEARNERS = ("flat", "hrl", "hybrid")

# -- the size of a study ----------------------------------------------------------------------
# Every value above is bounded on its own; these bound what the values multiply to: the work and
# the arrays a plan (f16rl.experiments.pendulum.study.plan) implies. Within each range a config
# could otherwise plan 8.3e9 episodes (255 x 255 x 255 pairs at 100000 samples per pair) and end
# in an ArrayMemoryError, or run for months, after its run folder exists. Measured here (README,
# benchmarks/bench_pendulum.py): the packaged study is 36 training runs, 407 k episodes (8.1e7
# plant steps) in about a minute, its log about 140 bytes per episode.
#: plant steps of a whole plan, training (200 per episode) and evaluations (200 per validation and
#: test seed per evaluation; PD on its test sets): 1e10 is about 120x the packaged study (2 h here, a log of ~7 GB); the
#: study also keeps every training episode's return (8 bytes each) until the report is written
MAX_PLAN_STEPS = 10**10
#: state-action pairs of all training runs together: every run's Q-table and visit counts (16
#: bytes per pair) stay in the study's result for the report and figures; 2e8 pairs = 3.2 GB
MAX_PLAN_PAIRS = 2 * 10**8
#: training episodes of one run between two evaluations: one kernel call's buffers hold all of
#: them (the option of every step, 200 x 8 bytes per episode, and the log's copies, ~2.5 kB per
#: episode in all); 200 k episodes = 0.5 GB
MAX_CHUNK_EPISODES = 200_000
#: scores one run holds in its learning curve until it ends (evaluations x (validation + test
#: seeds), Python floats of ~32 bytes each): 1e7 = 0.3 GB
MAX_RUN_SCORES = 10**7
#: lower-half seeds the seed sets take from Pendulum-v1's resets (training pool, validation set and
#: PD's test sets, the first of which is the test set), about two resets of ~80 us each per seed:
#: 300 k seeds = ~50 s before the study starts (the packaged sets: 7200)
MAX_SET_SEEDS = 300_000


@dataclass(frozen=True)
class PlanSize:
    """What a plan of the study adds up to (:meth:`PendulumConfig.plan_size`)."""

    runs: int  # training runs
    episodes: int  # training episodes of all runs
    steps: int  # plant steps: training, validation and test-set evaluations, with the PD controller's
    pairs: int  # state-action pairs of all runs' tables
    chunk: int  # the most training episodes of one run between two evaluations
    scores: int  # the most validation and test-set scores of one run's evaluations
    seeds: int  # lower-half seeds of all seed sets together (the test set inside PD's test sets)


@dataclass(frozen=True)
class PendulumConfig:
    env_id: str
    episode_steps: int
    test_first: int
    test_size: int
    train_first: int
    train_size: int
    validation_first: int
    validation_size: int
    samples_per_pair: int
    discount: float
    alpha: float
    greedy_start: float
    greedy_end: float
    theta_bins: int
    thdot_bins: int
    torque_bins: int
    sweep_torque_bins: tuple[int, ...]
    table54_episodes: int
    figure_torque_bins: int
    runs: int
    curve_points: int
    quick_runs: int
    quick_episode_fraction: float
    pd_test_sets: int
    max_steps: int
    slope_sign_change: bool
    slope_peak: bool
    p_gain: float
    d_gain: float
    balance_angle: float
    balance_speed: float
    zero_torque_speed: float
    thesis_table53: tuple[tuple[int, int, float, float], ...]  # (torque bins, episodes, mean, std)
    thesis_table54: tuple[tuple[str, int, float, float], ...]  # (method, episodes, mean, std)

    # -- what the kernels take ------------------------------------------------------------
    def theta_discretiser(self) -> Discretiser:
        """Eq. 5.2: equidistant bins of the normalised angle over [-pi, pi)."""
        return Discretiser(self.theta_bins, math.pi)

    def thdot_discretiser(self) -> Discretiser:
        """Eq. 5.3 / 5.5: equidistant bins over [-8, 8] rad/s."""
        return Discretiser(self.thdot_bins, MAX_SPEED_RADS)

    def torques(self, n: int | None = None) -> np.ndarray:
        """Eq. 5.4 / 5.6: n equidistant torques over [-2, 2] N m (the core's action law)."""
        return np.array(Discretiser(int(n or self.torque_bins), MAX_TORQUE_NM, centred=False).values)

    def pd_array(self) -> np.ndarray:
        return np.array([self.p_gain, self.d_gain, self.balance_angle, self.balance_speed, self.zero_torque_speed])

    def episodes_for(self, n_torques: int) -> int:
        """Table 5.3's rule: episodes x steps = bins_theta x bins_thdot x torques x s/sap."""
        return self.theta_bins * self.thdot_bins * n_torques * self.samples_per_pair // self.episode_steps

    @property
    def n_states(self) -> int:
        return self.theta_bins * self.thdot_bins

    # -- what a plan adds up to ----------------------------------------------------------------
    def planned_runs(self, quick: bool = False, runs: int | None = None) -> list[tuple[int, int]]:
        """(episodes, actions) of every training run of the plan, in the order and with the
        episode counts of :func:`f16rl.experiments.pendulum.study.plan` (a test holds the two equal):
        Table 5.3's sweep, Table 5.4's flat / hrl / hybrid (hybrid: + the PD option), Fig. 5.4's run."""
        n_runs = int(runs if runs is not None else (self.quick_runs if quick else self.runs))
        frac = self.quick_episode_fraction if quick else 1.0

        def eps(n: int) -> int:
            return max(1, int(math.ceil(n * frac)))

        out = [(eps(self.episodes_for(n)), n) for n in self.sweep_torque_bins for _ in range(n_runs)]
        out += [(eps(self.table54_episodes), self.torque_bins + (kind == "hybrid"))
                for kind in LEARNERS for _ in range(n_runs)]
        out.append((eps(self.episodes_for(self.figure_torque_bins)), self.figure_torque_bins))
        return out

    def plan_size(self, quick: bool = False, runs: int | None = None) -> PlanSize:
        """The totals of a plan (:meth:`planned_runs`): what :func:`check_plan` bounds. Evaluations
        as learners.train makes them: every max(1, episodes // points) episodes and at the end."""
        episodes = steps = pairs = chunk = scores = 0
        jobs = self.planned_runs(quick, runs)
        for n_episodes, n_actions in jobs:
            points = max(1, min(self.curve_points, n_episodes))
            every = max(1, n_episodes // points)
            evaluations = -(-n_episodes // every)
            episodes += n_episodes
            steps += (n_episodes + evaluations * (self.validation_size + self.test_size)) * self.episode_steps
            pairs += self.n_states * n_actions
            chunk = max(chunk, every)
            scores = max(scores, evaluations * (self.validation_size + self.test_size))
        steps += self.pd_test_sets * self.test_size * self.episode_steps  # the PD controller on its test sets
        seeds = self.train_size + self.validation_size + self.pd_test_sets * self.test_size
        return PlanSize(len(jobs), episodes, steps, pairs, chunk, scores, seeds)


def config_text(path: str | Path | None = None) -> str:
    """The TOML text of data/pendulum.toml or of ``path`` (read as every settings file is:
    f16rl.settings.read_text)."""
    if path is None:
        return S.package_text("data/pendulum.toml")
    return S.read_text(path, "pendulum config")


def load_config(path: str | Path | None = None) -> PendulumConfig:
    """data/pendulum.toml, or the complete TOML at ``path``; ConfigError on any mistake."""
    return load_config_text(config_text(path), str(path or "pendulum.toml"))


def check_plan(cfg: PendulumConfig, source: str = "pendulum.toml", quick: bool = False,
               runs: int | None = None) -> PlanSize:
    """The plan of ``cfg`` (``quick``, ``runs`` per learner as ``f16rl pendulum`` gives them)
    within the limits above (MAX_PLAN_STEPS, MAX_PLAN_PAIRS, MAX_CHUNK_EPISODES, MAX_RUN_SCORES,
    MAX_SET_SEEDS),
    or a one-line ConfigError naming ``source`` and what to lower. Python integers throughout:
    no product overflows."""
    size = cfg.plan_size(quick, runs)
    n_runs = int(runs if runs is not None else (cfg.quick_runs if quick else cfg.runs))
    plan = f"{'--quick, ' if quick else ''}{n_runs} run{'s' if n_runs != 1 else ''} per learner"
    head = f"{source}: the study ({plan}) plans"
    if size.steps > MAX_PLAN_STEPS:
        raise ConfigError(f"{head} {size.steps:.3g} plant steps ({size.runs} training runs of {size.episodes} "
                          f"episodes in all, and their validation and test-set evaluations), more than the "
                          f"{MAX_PLAN_STEPS:.0e} a study may take (hours here): lower [study] runs, table54_episodes, "
                          "curve_points or pd_test_sets, [learning] samples_per_pair or the bins, or [seeds] test_size "
                          "or validation_size")
    if size.pairs > MAX_PLAN_PAIRS:
        raise ConfigError(f"{head} {size.pairs:.3g} state-action pairs over its {size.runs} training runs' tables "
                          f"(all kept for the report), more than {MAX_PLAN_PAIRS:.0e}: lower [study] runs or "
                          "the [learning] / [study] bins")
    if size.chunk > MAX_CHUNK_EPISODES:
        raise ConfigError(f"{head} {size.chunk} training episodes between two evaluations of one run (held in "
                          f"memory at once), more than {MAX_CHUNK_EPISODES}: raise [study] curve_points or "
                          "lower the episodes")
    if size.scores > MAX_RUN_SCORES:
        raise ConfigError(f"{head} {size.scores} validation and test-set scores in one run's learning curve, more "
                          f"than {MAX_RUN_SCORES:.0e}: lower [study] curve_points or [seeds] test_size or "
                          "validation_size")
    if size.seeds > MAX_SET_SEEDS:
        raise ConfigError(f"{source}: the seed sets take {size.seeds} lower-half seeds from Pendulum-v1's resets "
                          f"(training pool, validation set, {cfg.pd_test_sets} PD test sets), more than "
                          f"{MAX_SET_SEEDS}: lower [seeds] train_size, validation_size or test_size, or "
                          "[study] pd_test_sets")
    return size


#: a key of thesis.table53: torque bins written in ASCII digits (str.isdigit takes "²", which int refuses)
_TORQUE_KEY = re.compile(r"[0-9]{1,3}")


def _thesis_row(where: Where, key: str, v, first: S.Spec) -> tuple:
    if not (isinstance(v, list) and len(v) == 3 and first.accepts(v[0]) and S.is_number(v[1]) and S.is_number(v[2])):
        raise where.error(key, f"expected [episodes, mean, std] (an integer >= 0 and two numbers), got {v!r}")
    return int(v[0]), float(v[1]), float(v[2])


def load_config_text(text: str, name: str = "pendulum.toml") -> PendulumConfig:
    """A config from its TOML text (a log keeps the text it ran with)."""
    return _config_of(S.parse_toml(text, name, "pendulum config"), name)


#: keys added after pendulum logs were first written: a log's own config text may lack them, and
#: none of them changes how an episode is flown (the validation set selects policies, PD's test
#: sets only score PD), so such a log replays with the packaged values filled in
ADDED_KEYS = {"seeds": ("validation_first", "validation_size"), "study": ("pd_test_sets",)}


def load_logged_config_text(text: str, name: str = "the log's pendulum config") -> PendulumConfig:
    """The config a pendulum log ran with (:func:`load_config_text`), with the keys of
    :data:`ADDED_KEYS` that an older log lacks taken from the packaged config."""
    import tomllib

    raw = S.parse_toml(text, name, "pendulum config")
    packaged = tomllib.loads(config_text(None))
    for sec, keys in ADDED_KEYS.items():
        if isinstance(raw.get(sec), dict):
            for k in keys:
                raw[sec].setdefault(k, packaged[sec][k])
    return _config_of(raw, name)


def _config_of(raw: dict, name: str) -> PendulumConfig:
    top = Where(name)
    S.check_keys(top, raw, _SCHEMA, _SCHEMA)
    flat: dict = {}
    for sec, specs in _SCHEMA.items():
        where = top.at(sec)
        got = S.table(top, raw, sec)
        S.check_keys(where, got, specs, specs)
        for k, spec in specs.items():
            flat[k if sec != "thesis" else f"thesis_{k}"] = spec.check(where, k, got[k])
    where = top.at("thesis.table53")
    t53 = []
    for n, v in flat["thesis_table53"].items():
        if not (_TORQUE_KEY.fullmatch(n) and 2 <= int(n) <= 255):
            raise where.error(n, "expected torque bins (an integer in [2, 255]) as the key")
        t53.append((int(n), *_thesis_row(where, n, v, S.Int(0))))
    where = top.at("thesis.table54")
    S.check_keys(where, flat["thesis_table54"], METHODS, METHODS)
    t54 = tuple((m, *_thesis_row(where, m, v, S.Int(0))) for m, v in flat["thesis_table54"].items())
    flat["thesis_table53"], flat["thesis_table54"] = tuple(t53), t54
    cfg = PendulumConfig(**flat)
    for quick in (False, True):  # the two plans the file makes without --runs
        check_plan(cfg, name, quick)
    from f16rl.experiments.pendulum.env import check_seed_sets

    check_seed_sets(cfg, name)  # training, validation and test seeds pairwise disjoint (Pendulum-v1's resets)
    return cfg
