"""The 100 Hz series of an episode, built one way for the run that logs it and for replay.

Row k (k = 0 .. n-1) is step k at ``t = k dt``: the state x_k the controller saw
(deviation from trim), per layer (top first) its reference, error (= reference - tracked
state of x_k) and action value (reference handed down, or elevator command for the bottom
layer), the top layer's action index (the active option), and the reward of the step,
``-|r[k+1] - x_{k+1}[tracked top]|`` (the kernels' convention). The input u_k is not a
column: its elevator command is the bottom layer's action and its thrust the velocity
hold's ``-gain * V`` (a noisy float64 column that was ~10 % of the compressed log). An
open-loop thrust command, when an episode has one, is the column ``T_cmd`` (lbf).
"""

from __future__ import annotations

import numpy as np

from f16rl.model import states
from f16rl.recording.records import ReplayContext
from f16rl.recording.schemas import field_name


def layer_columns(layer: str) -> tuple[str, str, str]:
    f = field_name(layer)
    return f"{f}_ref", f"{f}_err", f"{f}_action"


def layer_references(ctx: ReplayContext, reference: np.ndarray | None, actions: np.ndarray,
                     layer_values: np.ndarray | None = None) -> np.ndarray:
    """(n_layers, n) reference of each layer: the top's from the log, the others from the layer
    above (its action's table value, or its command in ``layer_values`` when given)."""
    n = actions.shape[1]
    refs = np.empty((len(ctx.layers), n))
    refs[0] = reference[:n] if reference is not None else np.nan
    for i in range(1, len(ctx.layers)):
        refs[i] = layer_values[i - 1, :n] if layer_values is not None else \
            np.asarray(ctx.action_values[i - 1])[actions[i - 1]]
    return refs


def rewards(ctx: ReplayContext, reference: np.ndarray | None, x: np.ndarray) -> np.ndarray:
    """Reward per step from states x_0..x_n (n+1 rows) and the top reference."""
    n = x.shape[0] - 1
    top = states.STATE_NAMES.index(ctx.tracked[0])
    if reference is None:
        return np.full(n, np.nan)
    r_next = reference[1:n + 1] if reference.shape[0] > n else reference[:n]
    return -np.abs(r_next - x[1:, top])


def episode_return(r: np.ndarray) -> float:
    """Sequential sum, as a loop ``ret += r`` computes it (np.sum is pairwise: different bits)."""
    return float(np.cumsum(r)[-1]) if r.size else 0.0


def build_series(ctx: ReplayContext, x: np.ndarray, u: np.ndarray, reference: np.ndarray | None,
                 actions: np.ndarray, thrust_cmd: np.ndarray | None = None,
                 layer_values: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Columns of the episode's series; ``x`` holds x_0..x_n (n+1 rows), ``u`` (n, 2).
    ``layer_values`` (n_layers, n): the command each layer handed down, where they are not
    table values (a layer's classical loop, hybrid HRL)."""
    n = actions.shape[1]
    cols: dict[str, np.ndarray] = {"t": np.arange(n) * ctx.dt_s}
    for j, name in enumerate(states.STATE_NAMES):
        cols[name] = x[:n, j]
    refs = layer_references(ctx, reference, actions, layer_values)
    for i, layer in enumerate(ctx.layers):
        c_ref, c_err, c_act = layer_columns(layer)
        tracked = states.STATE_NAMES.index(ctx.tracked[i])
        cols[c_ref] = refs[i]
        cols[c_err] = refs[i] - x[:n, tracked]
        cols[c_act] = layer_values[i, :n] if layer_values is not None else \
            np.asarray(ctx.action_values[i])[actions[i]]
    cols["option"] = actions[0].astype(np.float64)
    cols["reward"] = rewards(ctx, reference, x)
    if thrust_cmd is not None:
        cols["T_cmd"] = np.asarray(thrust_cmd, dtype=np.float64)[:n]
    return cols
