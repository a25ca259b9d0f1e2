"""Episode plot in the style of the thesis's Fig. 18-22: per layer, reference and response,
error, and action, over time."""

from __future__ import annotations

import os
from pathlib import Path


from f16rl.errors import LogError
from f16rl.model import states
from f16rl.recording.series import layer_columns

_UNIT = dict(zip(states.STATE_NAMES, states.STATE_UNITS))


def check_plot_path(path: str | os.PathLike) -> Path:
    """``path`` if it names a figure file (.png, .pdf or .svg), else a one-line LogError."""
    from f16rl.fileio import FIGURE_FORMATS

    path = Path(path)
    if path.suffix[1:].lower() not in FIGURE_FORMATS:
        raise LogError(f"--plot needs a file name ending in {', '.join('.' + f for f in FIGURE_FORMATS[:-1])} "
                       f"or .{FIGURE_FORMATS[-1]} (got {str(path)!r})")
    return path


def plot_episode(result, path: str | os.PathLike) -> Path:
    """Draw the episode into ``path`` (.png, .pdf or .svg; parent folders created, written
    atomically); returns the path."""
    from f16rl.fileio import pyplot, save_figure

    path = check_plot_path(path)
    plt = pyplot()

    ctx, s = result.context, result.series
    t = s["t"]
    n = len(ctx.layers)
    fig, axes = plt.subplots(n, 3, figsize=(13, 2.6 * n + 0.6), sharex=True, squeeze=False)
    for i, layer in enumerate(ctx.layers):
        c_ref, c_err, c_act = layer_columns(ctx, i)  # a lower layer's reference is the action above
        var = ctx.tracked[i]
        unit = _UNIT[var]
        cmd = ctx.tracked[i + 1] if i + 1 < n else "delta_e"
        ax = axes[i, 0]
        ax.plot(t, s[c_ref], "k--", lw=1, label=f"{var} reference")
        ax.plot(t, s[var], "C0", lw=1.2, label=f"{var}")
        ax.set_ylabel(f"{var} [{unit}]")
        ax.legend(loc="best", fontsize=7)
        axes[i, 1].plot(t, s[c_err], "C3", lw=1)
        axes[i, 1].axhline(0.0, color="0.7", lw=0.6)
        axes[i, 1].set_ylabel(f"{var} error [{unit}]")
        axes[i, 2].step(t, s[c_act], "C2", where="post", lw=1, label=f"{cmd} command")
        axes[i, 2].plot(t, s[cmd], "C1", lw=0.8, alpha=0.8, label=f"{cmd}")
        axes[i, 2].set_ylabel(f"{layer} action [{_UNIT[cmd]}]")
        axes[i, 2].legend(loc="best", fontsize=7)
        axes[i, 0].set_title(layer, fontsize=9, loc="left")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    info = result.info
    fig.suptitle(f"episode {result.episode}: {info.get('kind')} {info.get('stage')} on {ctx.plant}, "
                 f"return {result.replay_return if result.replay_return is not None else float('nan'):.4g}",
                 fontsize=10)
    fig.tight_layout()
    try:
        return save_figure(fig, path, dpi=110)
    except (OSError, ValueError) as exc:
        from f16rl.recording.export import os_reason

        plt.close(fig)
        reason = os_reason(exc, path) if isinstance(exc, OSError) else exc
        raise LogError(f"cannot write plot {path}: {reason}") from None
