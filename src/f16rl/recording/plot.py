"""Episode plot in the style of the thesis's Fig. 18-22: per layer, reference and response,
error, and action, over time.

A 100 Hz series that switches hundreds of times (the elevator command of a bang-bang
q - delta_e layer, its q error) would overplot to a solid band over a whole flight: such a
series is drawn as its running block mean with the block's min-max shaded (:func:`plot_dense`),
and one more row zooms the lowest layer into the busiest :data:`ZOOM_S` seconds
(:func:`busiest_window`), every 10 ms step visible. Legends sit above their panels, off the data."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from f16rl.errors import LogError
from f16rl.model import states
from f16rl.recording.series import layer_columns

_UNIT = dict(zip(states.STATE_NAMES, states.STATE_UNITS))

#: a series with more direction reversals than this is drawn as block mean and min-max band
MAX_REVERSALS = 300
#: about this many blocks across a dense series' span
N_BLOCKS = 300
#: the zoom row's window, seconds
ZOOM_S = 2.0


def check_plot_path(path: str | os.PathLike) -> Path:
    """``path`` if it names a figure file (.png, .pdf or .svg), else a one-line LogError."""
    from f16rl.fileio import FIGURE_FORMATS

    path = Path(path)
    if path.suffix[1:].lower() not in FIGURE_FORMATS:
        raise LogError(f"--plot needs a file name ending in {', '.join('.' + f for f in FIGURE_FORMATS[:-1])} "
                       f"or .{FIGURE_FORMATS[-1]} (got {str(path)!r})")
    return path


def reversals(y) -> int:
    """How often ``y`` changes direction (the number of local extrema; NaN ignored)."""
    y = np.asarray(y, float)
    d = np.sign(np.diff(y[np.isfinite(y)]))
    d = d[d != 0]
    return int(np.count_nonzero(np.diff(d)))


def is_dense(y, max_reversals: int = MAX_REVERSALS) -> bool:
    """Would ``y``, drawn as a line over its whole span, overplot to a band?"""
    return reversals(y) > max_reversals


def plot_dense(ax, t, y, *, color: str, label: str, step: bool = False, lw: float = 1.0, ls: str = "-",
               max_reversals: int = MAX_REVERSALS, n_blocks: int = N_BLOCKS) -> float:
    """Draw ``y(t)`` readably: a plain (or step) line if it is not dense, else the mean of each
    of about ``n_blocks`` consecutive blocks as a line and the block's min-max as a light band.
    Returns the block length in seconds (0.0: drawn as it is), for the figure to say so."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if not is_dense(y, max_reversals) or y.size < 2 * n_blocks:
        if step:
            ax.step(t, y, where="post", color=color, lw=lw, ls=ls, label=label)
        else:
            ax.plot(t, y, color=color, lw=lw, ls=ls, label=label)
        return 0.0
    k = max(1, y.size // n_blocks)
    m = (y.size // k) * k
    blocks = y[:m].reshape(-1, k)
    tb = t[:m].reshape(-1, k)
    edges = np.append(tb[:, 0], tb[-1, -1])
    lo, hi = np.nanmin(blocks, axis=1), np.nanmax(blocks, axis=1)
    dt = (t[-1] - t[0]) / max(t.size - 1, 1)
    ax.fill_between(edges, np.append(lo, lo[-1]), np.append(hi, hi[-1]), step="post", color=color, alpha=0.22,
                    lw=0)
    ax.plot(tb.mean(axis=1), np.nanmean(blocks, axis=1), color=color, lw=lw, ls=ls, label=f"{label} (mean)")
    return float(k * dt)


def busiest_window(t, y, width_s: float = ZOOM_S) -> tuple[float, float]:
    """(start, end) of the ``width_s`` window of ``t`` in which ``y`` changes value most often
    (the first such window; the whole span if shorter)."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    if t.size < 2 or t[-1] - t[0] <= width_s:
        return (float(t[0]), float(t[-1])) if t.size else (0.0, width_s)
    dt = (t[-1] - t[0]) / (t.size - 1)
    w = max(1, int(round(width_s / dt)))
    changes = np.r_[0, np.cumsum(np.diff(y) != 0)]
    counts = changes[w:] - changes[:-w]
    i = int(np.argmax(counts))
    return float(t[i]), float(t[i] + width_s)


def legend_above(ax, ncol: int = 2, **kw):
    """A legend just above ``ax``, right-aligned, off the data (panel titles sit at the left)."""
    return ax.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), borderaxespad=0.1, fontsize=7, ncol=ncol,
                     frameon=False, handlelength=1.5, columnspacing=0.9, **kw)


def _title(result) -> str:
    info = result.info
    what = f"episode {result.episode}: {info.get('kind')} {info.get('stage')} on {result.context.plant}"
    ret = result.replay_return if result.replay_return is not None else info.get("return")
    extra = info.get("extra") or {}
    if isinstance(extra, dict) and extra.get("task") is not None:
        what += f", task {extra['task']}"
    if isinstance(ret, (int, float)) and math.isfinite(ret):
        what += f", return {ret:.4g}"
    return what


def plot_episode(result, path: str | os.PathLike) -> Path:
    """Draw the episode into ``path`` (.png, .pdf or .svg; parent folders created, written
    atomically); returns the path."""
    from f16rl.fileio import pyplot, save_figure

    path = check_plot_path(path)
    plt = pyplot()

    ctx, s = result.context, result.series
    t = np.asarray(s["t"], float)
    n = len(ctx.layers)
    bottom = n - 1
    zoom = n > 0 and t.size > 1 and t[-1] - t[0] > 2 * ZOOM_S and any(
        is_dense(s[c]) for c in (*layer_columns(ctx, bottom)[1:], ctx.tracked[bottom]) if c in s)
    rows = n + (1 if zoom else 0)
    fig = plt.figure(figsize=(13, 2.7 * rows + 0.8))
    grid = fig.add_gridspec(rows, 3)
    axes = np.empty((rows, 3), dtype=object)
    for r in range(rows):  # the layer rows share one time axis, the zoom row its own
        for c in range(3):
            share = (axes[0, 0] if (r, c) != (0, 0) else None) if r < n else (axes[n, 0] if c else None)
            axes[r, c] = fig.add_subplot(grid[r, c], sharex=share)
            if r < n - 1:
                axes[r, c].tick_params(labelbottom=False)
    blocks: list[float] = []
    for i, layer in enumerate(ctx.layers):
        c_ref, c_err, c_act = layer_columns(ctx, i)  # a lower layer's reference is the action above
        var = ctx.tracked[i]
        unit = _UNIT[var]
        cmd = ctx.tracked[i + 1] if i + 1 < n else "delta_e"
        ax = axes[i, 0]
        blocks.append(plot_dense(ax, t, s[c_ref], color="k", ls="--", label=f"{var} reference"))
        blocks.append(plot_dense(ax, t, s[var], color="C0", lw=1.2, label=f"{var}"))
        ax.set_ylabel(f"{var} [{unit}]")
        legend_above(ax)
        blocks.append(plot_dense(axes[i, 1], t, s[c_err], color="C3", label=f"{var} error"))
        axes[i, 1].axhline(0.0, color="0.7", lw=0.6)
        axes[i, 1].set_ylabel(f"{var} error [{unit}]")
        if is_dense(s[c_err]):
            legend_above(axes[i, 1], 1)
        blocks.append(plot_dense(axes[i, 2], t, s[c_act], color="C2", step=True, label=f"{cmd} command"))
        blocks.append(plot_dense(axes[i, 2], t, s[cmd], color="C1", lw=0.8, label=f"{cmd}"))
        axes[i, 2].set_ylabel(f"{layer} action [{_UNIT[cmd]}]")
        legend_above(axes[i, 2])
        axes[i, 0].set_title(layer, fontsize=9, loc="left")
    for ax in axes[n - 1] if n else ():
        ax.set_xlabel("t [s]")
    if zoom:
        layer = ctx.layers[bottom]
        c_ref, c_err, c_act = layer_columns(ctx, bottom)
        var, cmd = ctx.tracked[bottom], "delta_e"
        a, b = busiest_window(t, s[c_act])
        inside = (t >= a) & (t <= b)
        tz = t[inside]
        z0, z1, z2 = axes[n]
        z0.step(tz, s[c_ref][inside], "k--", where="post", lw=0.9, label=f"{var} reference")
        z0.plot(tz, s[var][inside], "C0", lw=1.0, marker=".", ms=2, label=var)
        z0.set_ylabel(f"{var} [{_UNIT[var]}]")
        z1.plot(tz, s[c_err][inside], "C3", lw=0.9, marker=".", ms=2, label=f"{var} error")
        z1.axhline(0.0, color="0.7", lw=0.6)
        z1.set_ylabel(f"{var} error [{_UNIT[var]}]")
        z2.step(tz, s[c_act][inside], "C2", where="post", lw=0.9, label=f"{cmd} command")
        z2.plot(tz, s[cmd][inside], "C1", lw=0.9, label=cmd)
        z2.set_ylabel(f"{layer} action [{_UNIT[cmd]}]")
        for ax in (z0, z2):
            legend_above(ax)
        z0.set_title("zoom: the gold window", fontsize=9, loc="left")
        from matplotlib.ticker import MaxNLocator

        for ax in axes[n]:
            ax.set_xlabel("t [s]")
            ax.set_xlim(a, b)
            ax.xaxis.set_major_locator(MaxNLocator(5))
        for ax in axes[bottom]:
            ax.axvspan(a, b, color="gold", alpha=0.35, lw=0)
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    title = _title(result)
    if any(blocks):
        title += (f"\nseries too dense to draw at 100 Hz: the mean of each {max(blocks):.2g} s, its min-max shaded"
                  + (f"; last row: the busiest {ZOOM_S:g} s of {ctx.layers[bottom]}, every 10 ms step" if zoom else ""))
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    except (OSError, ValueError) as exc:
        from f16rl.recording.export import os_reason

        plt.close(fig)
        reason = os_reason(exc, path) if isinstance(exc, OSError) else exc
        raise LogError(f"cannot write plot {path}: {reason}") from None
