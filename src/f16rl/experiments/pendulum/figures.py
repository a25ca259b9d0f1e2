"""The chapter's figures: time traces of seed 0 (Fig. 5.3, 5.4, 5.6, 5.8), policy maps
(Fig. 5.5, 5.7, 5.9) and learning curves. Angles in the thesis's convention (0 hanging
down, :func:`f16rl.experiments.pendulum.dynamics.thesis_angle`); "seed 0" is the test set's first seed."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from f16rl.fileio import pyplot, save_figure
from f16rl.experiments.pendulum import learners as L
from f16rl.experiments.pendulum.dynamics import MAX_SPEED_RADS, thesis_angle
from f16rl.experiments.pendulum.pd import balance_torque
from f16rl.experiments.pendulum.study import FIGURE54, TABLE53, TABLE54, StudyResult

_EXT, _PD = "#9ecae1", "#bdbdbd"


def _angles(theta: np.ndarray) -> np.ndarray:
    return np.array([thesis_angle(float(t)) for t in theta])


def _unwrapped_line(a: np.ndarray, *others: np.ndarray) -> tuple[np.ndarray, ...]:
    """The series with NaN where the angle wraps at +-pi (upright on the thesis's axis), so a
    line does not jump across the plot."""
    jump = np.r_[False, np.abs(np.diff(a)) > np.pi]
    out = []
    for y in (a,) + others:
        y = y.astype(np.float64).copy()
        y[jump] = np.nan
        out.append(y)
    return tuple(out)


def _shade(ax, mask: np.ndarray, color: str, label: str) -> None:
    t = np.arange(mask.size)
    if mask.any():
        ax.fill_between(t, 0, 1, where=mask, step="post", color=color, alpha=0.6, transform=ax.get_xaxis_transform(),
                        label=label, linewidth=0)


def trace_figure(flights: list[tuple[str, L.Flight, np.ndarray | None, np.ndarray | None]], path: Path) -> Path:
    """Columns of angle / velocity / torque traces; per column (title, flight, extended mask,
    PD mask)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, len(flights), figsize=(4.2 * len(flights), 6.5), sharex=True, squeeze=False)
    for c, (title, f, ext, pdm) in enumerate(flights):
        t = np.arange(f.theta.size)
        series = ((_unwrapped_line(_angles(f.theta))[0], "angle [rad] (0 = down)"), (f.thdot, "velocity [rad/s]"),
                  (np.append(f.torque, f.torque[-1]), "torque [N m]"))
        for r, (y, lab) in enumerate(series):
            ax = axes[r, c]
            if ext is not None:
                _shade(ax, ext, _EXT, "extended option")
            if pdm is not None:
                _shade(ax, pdm, _PD, "PD")
            if r == 2:
                ax.step(t, y, where="post", lw=1)
            else:
                ax.plot(t, y, lw=1)
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
        axes[0, c].set_title(f"{title}: total reward {f.total:.0f}")
        axes[0, c].set_ylim(-np.pi, np.pi)
        axes[2, c].set_xlabel("time step")
    handles: dict[str, object] = {}  # the shadings' legend, once, below the panels (off the data)
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    if handles:
        fig.tight_layout(rect=(0, 0.06, 1, 1))
        fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=len(handles), fontsize=8,
                   frameon=False)
    else:
        fig.tight_layout()
    return save_figure(fig, path)


def _columns(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells of the angle bins (Gymnasium's angle, centred odd bins) on the thesis's axis:
    the upright bin split at +-pi into two half cells. (x edges, bin index per column)."""
    c, h = n // 2, np.pi / n
    order = np.r_[np.arange(c, n), np.arange(0, c + 1)]
    edges = np.r_[-np.pi, -np.pi + h + 2 * h * np.arange(n), np.pi]
    return edges, order


def _policy_ax(ax, cfg, grid: np.ndarray, visited: np.ndarray, values: np.ndarray, labels: list[str], title: str,
               flight: L.Flight | None):
    """One policy map: grid (theta bins, thdot bins) of action indices, grey where unvisited."""
    plt = pyplot()
    n_th, n_v = grid.shape
    xe, order = _columns(n_th)
    ye = np.linspace(-MAX_SPEED_RADS, MAX_SPEED_RADS, n_v + 1)
    data = np.where(visited, values[grid].astype(np.float64), np.nan)[order].T
    from matplotlib.colors import ListedColormap

    # torques blue (negative) to red (positive), the PD option white as in Fig. 5.9, unvisited grey
    n_t = len(labels) - (1 if labels[-1] == "PD" else 0)
    colors = [plt.get_cmap("RdYlBu_r")(x) for x in np.linspace(0.0, 1.0, n_t)] + (["white"] if n_t < len(labels)
                                                                                 else [])
    cmap = ListedColormap(colors).with_extremes(bad="#8c8c8c")
    mesh = ax.pcolormesh(xe, ye, np.ma.masked_invalid(data), cmap=cmap, vmin=-0.5, vmax=len(labels) - 0.5,
                         edgecolors="face", linewidth=0)
    if flight is not None:
        a, w = _angles(flight.theta), flight.thdot
        aa, ww = _unwrapped_line(a, w)
        ax.plot(aa, ww, "k-", lw=0.8)
        ax.plot(a[::25], w[::25], "ko", ms=4, mfc="white")
        ax.plot(a[-1], w[-1], "k^", ms=6)
    ax.set_xlabel("angle [rad] (0 = down)")
    ax.set_ylabel("velocity [rad/s]")
    ax.set_title(title, fontsize=9)
    cb = plt.colorbar(mesh, ax=ax, ticks=range(len(labels)))
    cb.ax.set_yticklabels(labels, fontsize=7)


def _grid(cfg, policy: np.ndarray) -> np.ndarray:
    return np.asarray(policy).reshape(cfg.theta_bins, cfg.thdot_bins)


def policy_figure(cfg, r: L.TrainedRun, flight: L.Flight, title: str, path: Path) -> Path:
    """Fig. 5.5 / 5.7 (one map), Fig. 5.9 (hybrid: the map with PD, and PD converted to the
    nearest of the torques at each cell's centre)."""
    plt = pyplot()
    m = r.method
    visited = _grid(cfg, r.visits.sum(axis=1) > 0)
    tq = cfg.torques(m.n_torques)
    grid = _grid(cfg, r.policy)
    labels = [f"{v:+.2f}" for v in tq]
    panels = 2 if m.kind == "hybrid" else 1
    fig, axes = plt.subplots(1, panels, figsize=(6.2 * panels, 4.8), squeeze=False)
    if m.kind == "hybrid":
        vals = np.arange(m.n_actions)
        _policy_ax(axes[0, 0], cfg, grid, visited, vals, labels + ["PD"], f"{title}: with PD", flight)
        th_c = cfg.theta_discretiser().values  # bin centres of the equidistant bins
        v_c = np.linspace(-MAX_SPEED_RADS, MAX_SPEED_RADS, 2 * cfg.thdot_bins + 1)[1::2]
        conv = grid.copy()
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if grid[i, j] == m.pd_action:
                    u = balance_torque(float(th_c[i]), float(v_c[j]), cfg.p_gain, cfg.d_gain)
                    conv[i, j] = int(np.argmin(np.abs(tq - u)))
        _policy_ax(axes[0, 1], cfg, conv, visited, np.arange(m.n_torques), labels,
                   f"{title}: PD converted to {m.n_torques} torques", flight)
    else:
        _policy_ax(axes[0, 0], cfg, grid, visited, np.arange(m.n_torques), labels, title, flight)
    fig.tight_layout()
    return save_figure(fig, path)


def curves_figure(res: StudyResult, path: Path) -> Path:
    """Learning curves: test-set mean of the greedy policy over training episodes, mean of
    the runs with their min-max band, Table 5.4's learners and Table 5.3's sweep."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13.5, 4.2))
    groups = [(axes[0], TABLE54, k, res.cfg.torque_bins, k) for k in ("flat", "hrl", "hybrid")]
    groups += [(axes[1], TABLE53, "flat", n, f"{n} torques") for n in res.cfg.sweep_torque_bins]
    for ax, table, kind, n, label in groups:
        runs = res.of(table, kind, n)
        x = np.array([p.episodes for p in runs[0].curve])
        y = np.array([[p.test_mean for p in r.curve] for r in runs])
        many = f"{label}: mean of {len(runs)} runs, min-max shaded"
        (line,) = ax.plot(x, y.mean(axis=0), label=label if len(runs) == 1 else many)
        if len(runs) > 1:
            ax.fill_between(x, y.min(axis=0), y.max(axis=0), color=line.get_color(), alpha=0.2, lw=0)
    axes[0].axhline(float(res.pd_returns.mean()), color="k", ls="--", lw=1, label="PD")
    for ax, t in zip(axes, ("Table 5.4 learners", "Table 5.3 sweep (flat RL)")):
        ax.set_title(t)
        ax.set_xlabel("training episodes")
        ax.set_ylabel(f"test-set mean total reward\n(sum of \u2212cost, Eq. 5.1, over {res.cfg.episode_steps} steps)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # off the data
    fig.tight_layout()
    return save_figure(fig, path)


def write_figures(res: StudyResult, run_dir: Path) -> list[str]:
    """Every figure into run_dir; the file names, in report order."""
    cfg = res.cfg
    x0 = res.test_x0[0]
    names: list[str] = []
    pdf = L.pd_flight(cfg, x0)
    flights: dict[str, tuple[L.TrainedRun, L.Flight]] = {}
    for kind in ("flat", "hrl", "hybrid"):
        r = res.of(TABLE54, kind, cfg.torque_bins)[0]
        flights[kind] = (r, L.greedy_flight(cfg, r.method, r.policy, x0))
    # Fig. 5.3: PD, balance shaded
    trace_figure([("PD (Fig. 5.3)", pdf, None, pdf.action == 1)], run_dir / "fig5_3_pd_trace.png")
    names.append("fig5_3_pd_trace.png")
    # Fig. 5.4: flat RL with many torques (the figure's own run) and with the fewest of the sweep
    cols = []
    for table, n in ((FIGURE54, cfg.figure_torque_bins), (TABLE53, min(cfg.sweep_torque_bins))):
        r = res.of(table, "flat", n)[0]
        cols.append((f"flat RL {n} torques (Fig. 5.4)", L.greedy_flight(cfg, r.method, r.policy, x0), None, None))
    trace_figure(cols, run_dir / "fig5_4_flat_traces.png")
    names.append("fig5_4_flat_traces.png")
    r, f = flights["hrl"]
    trace_figure([("HRL (Fig. 5.6)", f, f.option_len > 1, None)], run_dir / "fig5_6_hrl_trace.png")
    names.append("fig5_6_hrl_trace.png")
    r, f = flights["hybrid"]
    pdm = f.action == r.method.pd_action
    trace_figure([("hybrid HRL (Fig. 5.8)", f, (f.option_len > 1) & ~pdm, pdm)], run_dir / "fig5_8_hybrid_trace.png")
    names.append("fig5_8_hybrid_trace.png")
    for kind, fig_no in (("flat", "5_5"), ("hrl", "5_7"), ("hybrid", "5_9")):
        r, f = flights[kind]
        name = f"fig{fig_no}_{kind}_policy.png"
        policy_figure(cfg, r, f, f"{kind} policy (Fig. {fig_no.replace('_', '.')})", run_dir / name)
        names.append(name)
    curves_figure(res, run_dir / "learning_curves.png")
    names.append("learning_curves.png")
    return names
