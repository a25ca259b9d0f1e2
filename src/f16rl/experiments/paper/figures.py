"""Figures of the paper report: learning curves (Fig. 11, 13, 15-17) and visit
histograms (Fig. 6, 12, 14), drawn from persisted :class:`~f16rl.experiments.paper.protocol.StageResult`s;
and the multi-seed report's figures (learning curves over seeds, score distributions per seed).

Every legend sits outside the data (beside or above its axes), every score axis names what the
score is and its unit: Eq. 10, ``-100 * mean |error| / D``, a percentage of the layer's domain
half-width D (:mod:`f16rl.learning.scoring`)."""

from __future__ import annotations

import functools
import warnings
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from f16rl.fileio import pyplot as _pyplot, save_figure as _save
from f16rl.hierarchy import FLAT_TASK, layer, strategy_label
from f16rl.tasks.flights import SCORE_DOMAIN_M

#: colour and marker of each HRL strategy in the layer figures (Fig. 15-17)
_STYLE = {"hrl": ("tab:red", "x"), "hrl_options": ("tab:blue", "+"), "hybrid": ("tab:green", "1"),
          "hybrid_options": ("tab:purple", "2"), "frl25": ("tab:orange", "^"), "frl97711": ("tab:brown", "v")}
#: (display order) of the strategies in the multi-seed figures
_ORDER = ("frl25", "frl97711", "hrl", "hrl_options", "hybrid", "hybrid_options")
#: samples are drawn in millions
_M = 1e6


# -- axis labels and legends -------------------------------------------------------------

@functools.lru_cache(maxsize=1)
def _default_config():
    from f16rl.learning.config import load_config

    return load_config(None)


def tracked(task: str) -> tuple[str, str]:
    """(variable, unit) whose error a task's Eq. 10 score measures: the layer's observed state;
    h for the flat agent."""
    if task == FLAT_TASK:
        return "h", "m"
    lay = layer(task)
    return lay.observed, lay.observed_unit


def score_domain(task: str, strategy: str | None = None, config=None) -> float:
    """Half-width D of the domain an Eq. 10 evaluation score of ``task`` is a percentage of:
    the learning config's (default: the packaged one) discretisation of the tracked variable,
    a flat strategy's own."""
    config = config if config is not None else _default_config()
    var, _ = tracked(task)
    if task == FLAT_TASK:
        flat = config.flat
        spec = flat[strategy] if strategy in flat else next(iter(flat.values()))
        return float(spec[var].domain)
    return float(config.discretisation[var].domain)


def score_label(task: str, domain: float, what: str = "evaluation score") -> str:
    """The y label of an Eq. 10 score: what it is and its unit, e.g.
    ``evaluation score (Eq. 10): -mean |q error|, % of 10 deg/s``."""
    var, unit = tracked(task)
    return f"{what} (Eq. 10):\n\u2212mean |{var} error|, % of {domain:g} {unit}"


VALIDATION_SCORE_LABEL = ("validation score (Eq. 10):\n\u2212mean |h error| over the tasks, "
                          f"% of {SCORE_DOMAIN_M:g} m")


def legend_beside(ax, **kw):
    """A legend to the right of ``ax``, outside the data (the figure must leave room for it)."""
    return ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, **kw)


def legend_above(ax, ncol: int, **kw):
    """A legend in one or two rows just above ``ax``, right-aligned (the panel letter stays at
    the left), outside the data."""
    return ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.01), borderaxespad=0.0, fontsize=8, ncol=ncol,
                     frameon=False, handlelength=1.6, columnspacing=1.0, **kw)


# -- learning curves -----------------------------------------------------------------------

def _interp(curves: Sequence[tuple[np.ndarray, np.ndarray]], n_grid: int):
    """(grid, values) of curves ((samples, scores) each) on one grid, NaN outside each curve."""
    grid = np.linspace(min(s[0] for s, _ in curves), max(s[-1] for s, _ in curves), n_grid)
    vals = np.full((len(curves), n_grid), np.nan)
    for i, (s, y) in enumerate(curves):
        inside = (grid >= s[0]) & (grid <= s[-1])
        vals[i, inside] = np.interp(grid[inside], s, y)
    return grid, vals


def _nan_stats(vals: np.ndarray):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(vals, 0), np.nanmin(vals, 0), np.nanmax(vals, 0)


def curve_envelope(runs: Sequence, n_grid: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(samples grid, mean, min, max) of the evaluation scores of ``runs``; each run is
    interpolated on the grid up to its last evaluation only (runs that stopped earlier
    drop out of the statistics, as in the paper's Fig. 16)."""
    curves = [(np.array([p["samples"] for p in r.curve], float), np.array([p["score"] for p in r.curve]))
              for r in runs if r.curve]
    if not curves:
        return (np.empty(0),) * 4
    grid, vals = _interp(curves, n_grid)
    return (grid, *_nan_stats(vals))


def plot_layer_curves(by_strategy: dict[str, Sequence], path: str | Path, title: str,
                      domain: float | None = None) -> Path:
    """Fig. 15-17: mean and min-max over runs per strategy, each run's best policy marked.
    ``domain``: the half-width the scores are a percentage of (default: the packaged learning
    config's, :func:`score_domain`)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 4.5))
    task = next((r.task for runs in by_strategy.values() for r in runs), None)
    for strategy, runs in by_strategy.items():
        if not runs:
            continue
        color, marker = _STYLE[strategy]
        label = strategy_label(strategy)
        grid, mean, lo, hi = curve_envelope(runs)
        ax.fill_between(grid / _M, lo, hi, color=color, alpha=0.2, lw=0)
        ax.plot(grid / _M, mean, color=color, lw=1.0, label=f"{label}: mean of {len(runs)} runs\n(min-max shaded)")
        ax.plot([r.samples_to_best / _M for r in runs], [r.best_score for r in runs], marker, color="k", ms=8,
                ls="none", label=f"{label}: best policy per run")
    ax.set_xlabel("training samples [millions]")
    if task is not None:
        ax.set_ylabel(score_label(task, domain if domain is not None else score_domain(task)))
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        legend_beside(ax)
    fig.tight_layout()
    return _save(fig, path)


def running_mean(y, k: int) -> np.ndarray:
    """Mean of the last up to ``k`` values at each point (the first points over fewer)."""
    y = np.asarray(y, float)
    if k <= 1 or y.size == 0:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    n = np.minimum(np.arange(1, y.size + 1), k)
    return (c[1:] - c[np.arange(1, y.size + 1) - n]) / n


def _noisy(ax, x, y, color: str, label: str, k: int) -> None:
    """A series of many noisy evaluations: each one thin and light, the running mean over ``k`` bold."""
    if k <= 1:
        ax.plot(x, y, color=color, lw=1.0, label=label)
        return
    ax.plot(x, y, color=color, lw=0.4, alpha=0.35)
    ax.plot(x, running_mean(y, k), color=color, lw=1.2, label=label)


def plot_flat_curve(stage, path: str | Path, title: str, domain: float | None = None) -> Path:
    """Fig. 11/13: score (A), convergence and exploration (B), |TD error| (C), alpha/epsilon (D)."""
    plt = _pyplot()
    c = stage.curve
    s = np.array([p["samples"] for p in c], float) / _M
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.4))
    a, b, cc, d = ax.ravel()
    dom = domain if domain is not None else score_domain(FLAT_TASK, stage.strategy)
    k = max(1, len(c) // 100)  # thousands of evaluations: each one thin and light, their running mean over k
    _noisy(a, s, [p["score"] for p in c], "C0", "evaluation score", k)
    a.plot([stage.samples_to_best / _M], [stage.best_score], "kx", ms=9, label=f"best {stage.best_score:.1f}")
    a.set_ylabel(score_label(FLAT_TASK, dom))
    legend_above(a, 3)
    _noisy(b, s, [100 * p["convergence"] for p in c], "C0", "convergence", k)
    _noisy(b, s, [p["exploration_pct"] for p in c], "C1", "exploration", k)
    b.set_ylabel("[%]")
    legend_above(b, 2)
    _noisy(cc, s, [p["td_error_mean"] for p in c], "C0", "mean |TD error|", k)
    cc.set_ylabel("mean |TD error| [reward]")
    legend_above(cc, 2)
    for key, lab in (("alpha_mean", "alpha mean"), ("alpha_min", "alpha min"), ("eps_mean", "eps mean"),
                     ("eps_min", "eps min")):
        d.plot(s, [p[key] for p in c], lw=1.0, label=lab)
    d.set_ylabel("learning rate alpha, exploration eps")
    legend_above(d, 4)
    for x, letter in zip(ax.ravel(), "ABCD"):
        x.set_xlabel("training samples [millions]")
        x.set_title(letter, loc="left")
        x.grid(alpha=0.3)
    fig.suptitle(title + (f"\n(A-C thin: each of the {len(c):,d} evaluations; bold: their running mean over {k})"
                          if k > 1 else ""))
    fig.tight_layout()
    return _save(fig, path)


# -- visit histograms ----------------------------------------------------------------------

def plot_layer_visits(stages: dict[str, object], edges_values: np.ndarray, path: str | Path, title: str,
                      xlabel: str) -> Path:
    """Fig. 6: state visit counts of a layer's error state, one bar series per stage."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4))
    width = 0.8 / max(len(stages), 1)
    x = np.arange(len(edges_values))
    for i, (label, st) in enumerate(stages.items()):
        ax.bar(x + (i - (len(stages) - 1) / 2) * width, st.visits.sum(axis=1), width,
               label=f"{label}\n(N = {st.samples:,d} samples)")
    ax.set_xticks(x, [f"{v:.1f}" for v in edges_values], rotation=90, fontsize=7)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("visits [samples]")
    ax.set_title(title)
    if stages:
        legend_beside(ax)
    fig.tight_layout()
    return _save(fig, path)


def flat_marginals(visits: np.ndarray, shape: tuple[int, int, int]) -> tuple[np.ndarray, ...]:
    """Visit counts per h_err, q, gamma bin and per action of a flat table (state index
    in C order over (h, q, gamma), as the kernels and ``flat_policy`` use)."""
    per_state = visits.sum(axis=1).reshape(shape)
    return per_state.sum(axis=(1, 2)), per_state.sum(axis=(0, 2)), per_state.sum(axis=(0, 1)), visits.sum(axis=0)


def plot_flat_visits(stage, shape: tuple[int, int, int], path: str | Path, title: str) -> Path:
    """Fig. 12/14: visits per h_err (A), gamma (B), q (C) bin and per elevator action (D)."""
    plt = _pyplot()
    h, q, g, act = flat_marginals(stage.visits, shape)
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5))
    for a, data, lab in zip(ax.ravel(), (h, g, q, act), ("A: h_err bin", "B: gamma bin", "C: q bin",
                                                          "D: delta_e action")):
        a.bar(np.arange(data.size), data)
        a.set_title(lab, loc="left")
        a.set_xlabel("bin index" if lab[0] != "D" else "action index")
        a.set_ylabel("visits [samples]")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


# -- over seeds (the multi-seed report) ------------------------------------------------------

def _ordered(strategies) -> list[str]:
    return sorted(strategies, key=lambda s: (_ORDER.index(s) if s in _ORDER else len(_ORDER), s))


def seed_curve_bands(per_seed: Mapping[int, Sequence], n_grid: int = 200):
    """(samples grid, mean, min, max, n) over seeds of one strategy's learning curve: each
    seed's curve is the mean over its runs (:func:`curve_envelope`), drawn up to its last
    evaluation; ``n`` counts the seeds still training at each grid point (a seed that
    stopped earlier drops out, as a run does in :func:`curve_envelope`)."""
    curves = []
    for runs in per_seed.values():
        g, m, _, _ = curve_envelope(runs, n_grid)
        ok = np.isfinite(m)
        if ok.any():
            curves.append((g[ok], m[ok]))
    if not curves:
        return (np.empty(0),) * 5
    grid, vals = _interp(curves, n_grid)
    return (grid, *_nan_stats(vals), np.isfinite(vals).sum(axis=0))


#: the panels of the multi-seed learning-curve figure: (task, panel title)
SEED_CURVE_PANELS = (("q_delta_e", "q - delta_e layer (Fig. 15)"), ("gamma_q", "gamma - q layer (Fig. 16)"),
                     ("h_gamma", "h - gamma layer (Fig. 17)"), (FLAT_TASK, "flat RL (Fig. 11, 13)"))


def plot_seed_curves(curves: Mapping[tuple[str, str], Mapping[int, Sequence]], path: str | Path, title: str,
                     domains: Mapping[tuple[str, str], float] | None = None) -> Path:
    """Learning curves over seeds, one panel per layer (and the flat agents): per strategy the
    mean over seeds of each seed's mean-over-runs curve, the min-max over seeds shaded.
    ``curves``: (strategy, task) -> seed -> that seed's runs (StageResults); ``domains``:
    (strategy, task) -> the score's domain half-width (default :func:`score_domain`)."""
    plt = _pyplot()
    panels = [(t, name) for t, name in SEED_CURVE_PANELS if any(k[1] == t for k in curves)]
    ncol = 2 if len(panels) > 1 else 1
    nrow = -(-len(panels) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(6.2 * ncol, 3.7 * nrow + 1.0), squeeze=False)
    handles: dict[str, object] = {}
    for ax, (task, name) in zip(axes.ravel(), panels):
        dom = None
        for strategy in _ordered({s for s, t in curves if t == task}):
            per_seed = curves[(strategy, task)]
            grid, mean, lo, hi, n = seed_curve_bands(per_seed)
            if grid.size == 0:
                continue
            color, _ = _STYLE.get(strategy, ("0.3", "o"))
            most = n >= max(1, -(-len(per_seed) // 2))  # at least half the seeds still training
            ax.fill_between(grid / _M, lo, hi, where=most & (n > 1), color=color, alpha=0.18, lw=0)
            (line,) = ax.plot(grid / _M, np.where(most, mean, np.nan), color=color, lw=1.1)
            ax.plot(grid / _M, np.where(most, np.nan, mean), color=color, lw=0.6, alpha=0.6)
            handles.setdefault(strategy, line)
            if dom is None:
                dom = (domains or {}).get((strategy, task)) or score_domain(task, strategy)
        ax.set_title(name, fontsize=10, loc="left")
        ax.set_xlabel("training samples [millions]")
        ax.set_ylabel(score_label(task, dom if dom is not None else score_domain(task)), fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(panels):]:
        ax.axis("off")
    n_seeds = max((len(v) for v in curves.values()), default=0)
    labels = [f"{strategy_label(s)}" for s in handles]
    fig.suptitle(f"{title}\nmean over {n_seeds} seeds of each seed's mean over its runs, shaded: min-max over "
                 "the seeds; a seed drops out after its last evaluation\n(thin line, no band: fewer than half the "
                 "seeds still training)", fontsize=10)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    if handles:
        fig.legend(list(handles.values()), labels, loc="lower center", ncol=min(len(handles), 6), fontsize=9,
                   frameon=False, bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)


#: task sets as the legends name them
_SET_NAMES = {"tuning": "tuning", "heldout": "held-out"}


def _log_negative_axis(ax, lo: float, hi: float) -> None:
    """Scores all below zero spanning decades (magnitudes ``lo`` .. ``hi``): a log axis of the
    negative values (symlog, linear only inside +-lo, which no point reaches), ticks 1-2-5."""
    from matplotlib.ticker import FixedLocator, NullLocator

    ax.set_yscale("symlog", linthresh=lo)
    ax.set_ylim(-hi * 1.25, -lo / 1.25)
    ticks = [-m * 10.0 ** e for e in range(int(np.floor(np.log10(lo))) - 1, int(np.ceil(np.log10(hi))) + 1)
             for m in (1, 2, 5) if lo / 1.25 <= m * 10.0 ** e <= hi * 1.25]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.set_yticklabels([f"{t:g}" for t in ticks])


def plot_seed_scores(scores: Mapping[str, Mapping[str, Mapping[str, Mapping[int, float]]]], path: str | Path,
                     title: str) -> Path:
    """Validation score distributions: one panel per plant, per strategy (x) and task set
    (side by side) a box over the seeds and one point per seed. ``scores``: plant -> strategy
    label -> task set -> seed -> Eq. 10 mean over the set's tasks."""
    plt = _pyplot()
    plants = list(scores)
    fig, axes = plt.subplots(len(plants), 1, figsize=(11, 3.6 * len(plants) + 0.8), squeeze=False)
    sets = list(dict.fromkeys(ts for p in scores.values() for by in p.values() for ts in by))
    colors = dict(zip(sets, ("tab:blue", "tab:orange", "tab:green", "tab:red")))
    width = 0.8 / max(len(sets), 1)
    rng = np.random.default_rng(0)  # the strip's horizontal jitter only
    for ax, plant in zip(axes[:, 0], plants):
        labels = list(scores[plant])
        for j, ts in enumerate(sets):
            off = (j - (len(sets) - 1) / 2) * width
            pos, data = [], []
            for i, lab in enumerate(labels):
                vals = [v for v in scores[plant][lab].get(ts, {}).values() if v is not None and np.isfinite(v)]
                if vals:
                    pos.append(i + off)
                    data.append(vals)
            if not data:
                continue
            ax.boxplot(data, positions=pos, widths=width * 0.8, whis=(0, 100), showfliers=False, manage_ticks=False,
                       medianprops=dict(color=colors[ts]), boxprops=dict(color=colors[ts], alpha=0.6),
                       whiskerprops=dict(color=colors[ts], alpha=0.6), capprops=dict(color=colors[ts], alpha=0.6))
            label = f"{_SET_NAMES.get(ts, ts)} set (one point per seed)"
            for x, vals in zip(pos, data):
                ax.scatter(x + rng.uniform(-0.25, 0.25, len(vals)) * width, vals, s=14, color=colors[ts],
                           edgecolor="k", linewidth=0.4, zorder=3, label=label if x == pos[0] else None)
        ax.set_xticks(range(len(labels)), [lab.replace("hybrid ", "hybrid\n") for lab in labels])
        ax.set_xlim(-0.6, len(labels) - 0.4)
        ax.set_ylabel(VALIDATION_SCORE_LABEL, fontsize=8)
        ax.set_title(f"{plant} plant", fontsize=10, loc="left")
        ax.grid(alpha=0.3, axis="y")
        mags = np.abs([v for by in scores[plant].values() for s in by.values() for v in s.values()
                       if v is not None and np.isfinite(v)])
        if mags.size and mags.min() > 0 and mags.max() > 8 * mags.min():  # e.g. flat RL at -150, HRL at -20
            _log_negative_axis(ax, float(mags.min()), float(mags.max()))
            ax.set_ylabel(VALIDATION_SCORE_LABEL + "\n(log axis)", fontsize=8)
        if plant == plants[0]:
            legend_beside(ax)
    n_seeds = max((len(s) for p in scores.values() for by in p.values() for s in by.values()), default=0)
    fig.suptitle(f"{title}\nbox: median and quartiles over {n_seeds} seeds, whiskers the range; higher is better",
                 fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


#: the gid of the thesis's one-run line in each panel of :func:`flat_distribution_figure`
THESIS_LINE_GID = "thesis_run"


def flat_distribution_figure(scores: Mapping[str, Mapping[str, Mapping[str, Mapping[int, float]]]],
                             thesis: Mapping[str, float], title: str,
                             notes: Mapping[tuple[str, str, str], str] | None = None):
    """The flat agents' per-seed validation scores against the thesis's one run of each (issue 21
    item 5): one panel per plant (rows) and strategy (columns), per task set a box over the seeds
    and one point per seed, the thesis's run a dashed horizontal line (gid :data:`THESIS_LINE_GID`)
    at its score. ``scores``: plant -> strategy label -> task set -> seed -> Eq. 10 mean over the
    set's tasks; ``thesis``: strategy label -> the thesis's score; ``notes``: (plant, label, task
    set) -> a line under that set's tick (e.g. the thesis's percentile). The matplotlib figure,
    not yet saved (:func:`plot_flat_distributions` saves it)."""
    plt = _pyplot()
    plants = list(scores)
    labels = list(dict.fromkeys(lab for p in plants for lab in scores[p]))
    labels.sort(key=lambda lab: (lab not in thesis, list(thesis).index(lab) if lab in thesis else 0, lab))
    sets = list(dict.fromkeys(ts for p in plants for by in scores[p].values() for ts in by))
    colors = dict(zip(sets, ("tab:blue", "tab:orange", "tab:green", "tab:red")))
    notes = notes or {}
    fig, axes = plt.subplots(len(plants), len(labels), figsize=(4.6 * len(labels) + 1.0, 3.5 * len(plants) + 1.6),
                             squeeze=False)
    rng = np.random.default_rng(0)  # the strip's horizontal jitter only
    handles: dict[str, object] = {}
    for r, plant in enumerate(plants):
        for c, lab in enumerate(labels):
            ax = axes[r, c]
            by = scores[plant].get(lab, {})
            for j, ts in enumerate(sets):
                vals = [float(v) for v in by.get(ts, {}).values() if v is not None and np.isfinite(v)]
                if not vals:
                    continue
                ax.boxplot([vals], positions=[j], widths=0.5, whis=(0, 100), showfliers=False, manage_ticks=False,
                           medianprops=dict(color=colors[ts]), boxprops=dict(color=colors[ts], alpha=0.7),
                           whiskerprops=dict(color=colors[ts], alpha=0.7), capprops=dict(color=colors[ts], alpha=0.7))
                pts = ax.scatter(j + rng.uniform(-0.15, 0.15, len(vals)), vals, s=18, color=colors[ts], edgecolor="k",
                                 linewidth=0.4, zorder=3)
                handles.setdefault(f"{_SET_NAMES.get(ts, ts)} set: one point per seed", pts)
            head = f"{lab}, {plant} plant"
            if lab in thesis:
                v = float(thesis[lab])
                line = ax.axhline(v, color="k", ls="--", lw=1.3, zorder=4, gid=THESIS_LINE_GID)
                handles.setdefault("the thesis's one run (Table 8 average over its six tests)", line)
                head += f"; thesis's run {v:g}"
            ticks = [f"{_SET_NAMES.get(ts, ts)} set" + (f"\n{notes[(plant, lab, ts)]}" if (plant, lab, ts) in notes
                                                        else "") for ts in sets]
            ax.set_xticks(range(len(sets)), ticks, fontsize=8)
            ax.set_xlim(-0.6, len(sets) - 0.4)
            ax.set_title(head, fontsize=9, loc="left")
            ax.grid(alpha=0.3, axis="y")
            if c == 0:
                ax.set_ylabel(VALIDATION_SCORE_LABEL, fontsize=8)
    n_seeds = max((len(s) for p in scores.values() for by in p.values() for s in by.values()), default=0)
    fig.suptitle(f"{title}\nbox: median and quartiles over {n_seeds} seeds, whiskers the range; higher is better",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(len(handles), 3), fontsize=8,
                   frameon=False, bbox_to_anchor=(0.5, 0.0))
    return fig


def plot_flat_distributions(scores: Mapping[str, Mapping[str, Mapping[str, Mapping[int, float]]]],
                            thesis: Mapping[str, float], path: str | Path, title: str,
                            notes: Mapping[tuple[str, str, str], str] | None = None) -> Path:
    """:func:`flat_distribution_figure` saved to ``path``."""
    return _save(flat_distribution_figure(scores, thesis, title, notes), path)


# -- samples to a score (efficiency.py) ------------------------------------------------------

def heldout_bands(per_seed: Mapping[int, Sequence], cost: str, n_grid: int = 160):
    """(cost grid, median, min, max, n) over seeds of one strategy's controller curve
    (efficiency.CurvePoint lists) against ``cost`` ("steps" or "decisions"), on a log grid: a
    seed's held-out score at cost x is that of its last point at or below x; a seed counts from
    its first point to its end (``n``: the seeds there)."""
    curves = [(np.array([getattr(p, cost) for p in c], float), np.array([p.heldout_score for p in c]))
              for c in per_seed.values() if c]
    if not curves:
        return (np.empty(0),) * 5
    lo, hi = min(x[0] for x, _ in curves), max(x[-1] for x, _ in curves)
    grid = np.geomspace(lo, hi, n_grid) if hi > lo else np.array([lo])
    vals = np.full((len(curves), grid.size), np.nan)
    for i, (x, y) in enumerate(curves):
        k = np.searchsorted(x, grid * (1 + 1e-12), side="right") - 1
        inside = (k >= 0) & (grid <= x[-1] * (1 + 1e-12))
        vals[i, inside] = y[k[inside]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return grid, np.nanmedian(vals, 0), np.nanmin(vals, 0), np.nanmax(vals, 0), np.isfinite(vals).sum(0)


def plot_heldout_curves(curves: Mapping[str, Mapping[int, Sequence]], path: str | Path, title: str,
                        thresholds: Sequence[float] = ()) -> Path:
    """The held-out score of each strategy's controller against its whole cost (efficiency.py),
    in plant steps (left) and decisions (right), log axes: the median over seeds, shaded the
    min-max over the seeds (one seed: its curve); the thresholds of samples-to-a-score dashed.
    ``curves``: strategy -> seed -> that seed's controller curve."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12.4, 4.6))
    handles: dict[str, object] = {}
    lo_all, hi_all = np.inf, 0.0
    for ax, cost, xlabel in zip(axes, ("steps", "decisions"),
                                ("plant steps of every run the controller needed (100 Hz)",
                                 "decisions of every run the controller needed (the thesis's samples)")):
        for strategy in _ordered(curves):
            grid, med, lo, hi, n = heldout_bands(curves[strategy], cost)
            if grid.size == 0:
                continue
            color, _ = _STYLE.get(strategy, ("0.3", "o"))
            most = n >= max(1, -(-len(curves[strategy]) // 2))
            if len(curves[strategy]) > 1:
                ax.fill_between(grid, lo, hi, where=most & (n > 1), color=color, alpha=0.18, lw=0, step="post")
            (line,) = ax.step(grid, np.where(most, med, np.nan), where="post", color=color, lw=1.2)
            handles.setdefault(strategy, line)
            fin = np.concatenate([lo[np.isfinite(lo)], hi[np.isfinite(hi)]])
            if fin.size:
                lo_all, hi_all = min(lo_all, -fin.max()), max(hi_all, -fin.min())
        for t in thresholds:
            ax.axhline(t, color="0.45", lw=0.8, ls="--")
            ax.annotate(f"{t:g}", (1.0, t), xycoords=("axes fraction", "data"), fontsize=7, color="0.35",
                        xytext=(2, 0), textcoords="offset points", va="center")
        ax.set_xscale("log")
        ax.set_xlabel(xlabel, fontsize=9)
        ax.set_ylabel(VALIDATION_SCORE_LABEL.replace("validation score", "held-out score"), fontsize=8)
        ax.grid(alpha=0.3, which="both")
    if np.isfinite(lo_all) and hi_all > 0:
        for ax in axes:
            _log_negative_axis(ax, max(min(lo_all, *[-t for t in thresholds if t < 0] or [lo_all]), 0.5),
                               max(hi_all, 1.0))
    n_seeds = max((len(v) for v in curves.values()), default=0)
    spread = f"median over {n_seeds} seeds, shaded: min-max over the seeds" if n_seeds > 1 else "one seed"
    fig.suptitle(f"{title}\n{spread}"
                 "; held-out tasks (never used to choose a setting), the best policy so far of every top-layer "
                 "run, the one chosen by the training signals", fontsize=9)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    if handles:
        fig.legend(list(handles.values()), [strategy_label(s) for s in handles], loc="lower center",
                   ncol=min(len(handles), 6), fontsize=9, frameon=False, bbox_to_anchor=(0.5, 0.0))
    return _save(fig, path)
