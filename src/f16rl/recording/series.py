"""The 100 Hz series of an episode, built one way for the run that logs it and for replay.

Row k (k = 0 .. n-1) is step k at ``t = k dt`` since the episode's start. Columns (format 3),
named by what they are, each once:

- (format 3.2, written by the recorder: schemas.SERIES_LEAD) ``episode``, the flight's episode
  number in the log, and ``task``, its validation task id or evaluation signal number
  (schemas.series_task): a viewer's filters (``.../series{task==6}.h``) pick one flight, and a
  reader the episode a row belongs to; a reader drops both (:func:`legacy_names`);
- ``t`` [s], then the state x_k the controller saw (deviation from trim, the nine states of
  :mod:`f16rl.model.states` in their units);
- per layer (top first), tracking state X: the top layer's reference ``X_ref``, every layer's
  error ``X_err`` (= reference - X of x_k) and its action value, named as what it commands:
  the reference of the layer below (``gamma_ref`` for h_gamma, ...) or, for the bottom layer,
  the elevator command ``delta_e_cmd`` [deg];
- ``reward``, ``-|r[k+1] - x_{k+1}[tracked top]|`` (the kernels' convention);
- ``T_cmd`` [lbf], an open-loop thrust command, when the episode has one.

The input u_k is not a column: its elevator command is ``delta_e_cmd`` and its thrust the
velocity hold's ``-gain * V`` (a noisy float64 column that was ~10 % of the compressed log).
:func:`column_notes` gives each column's meaning and unit (the message definition's comments).

Formats 1-2 wrote ``episode``, ``t``, the states, per layer ``<layer>_ref`` / ``_err`` /
``_action`` (a lower layer's ``_ref`` repeating the action above), ``option`` (the top layer's
action index), ``reward`` and ``T_cmd``; :func:`legacy_names` maps them to these names.
"""

from __future__ import annotations

import hashlib

import numpy as np

from f16rl.model import states
from f16rl.recording.records import ReplayContext
from f16rl.recording.schemas import field_name

_UNIT = dict(zip(states.STATE_NAMES, states.STATE_UNITS))
_MEANING = {
    "h": "altitude", "theta": "pitch angle", "V": "true airspeed", "alpha": "angle of attack", "q": "pitch rate",
    "gamma": "flight-path angle", "gamma_dot": "flight-path angular rate", "T": "engine thrust",
    "delta_e": "elevator position",
}


def command_name(ctx: ReplayContext, i: int) -> str:
    """The column of layer ``i``'s action value: the reference of the layer below, or the
    elevator command for the bottom layer."""
    return f"{ctx.tracked[i + 1]}_ref" if i + 1 < len(ctx.tracked) else states.INPUT_NAMES[states.DELTA_E_CMD]


def layer_columns(ctx: ReplayContext, i: int) -> tuple[str, str, str]:
    """(reference, error, action) columns of layer ``i`` (top first)."""
    tracked = ctx.tracked[i]
    return f"{tracked}_ref", f"{tracked}_err", command_name(ctx, i)


def _check_names(ctx: ReplayContext) -> None:
    if len(set(ctx.tracked)) != len(ctx.tracked):
        raise ValueError(f"layers {ctx.layers} track one state twice ({ctx.tracked}): their series columns "
                         "would share names")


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
    _check_names(ctx)
    n = actions.shape[1]
    cols: dict[str, np.ndarray] = {"t": np.arange(n) * ctx.dt_s}
    for j, name in enumerate(states.STATE_NAMES):
        cols[name] = x[:n, j]
    refs = layer_references(ctx, reference, actions, layer_values)
    cols[f"{ctx.tracked[0]}_ref"] = refs[0]
    for i in range(len(ctx.layers)):
        _, c_err, c_act = layer_columns(ctx, i)
        tracked = states.STATE_NAMES.index(ctx.tracked[i])
        cols[c_err] = refs[i] - x[:n, tracked]
        cols[c_act] = layer_values[i, :n] if layer_values is not None else \
            np.asarray(ctx.action_values[i])[actions[i]]
    cols["reward"] = rewards(ctx, reference, x)
    if thrust_cmd is not None:
        cols["T_cmd"] = np.asarray(thrust_cmd, dtype=np.float64)[:n]
    return cols


def column_notes(ctx: ReplayContext, names) -> dict[str, str]:
    """Meaning and unit of each series column ``names`` (the message definition's comments)."""
    notes = {"t": "time since the episode's start [s]", "T_cmd": "open-loop thrust command [lbf]",
             "delta_e_cmd": "elevator command [deg]",
             "episode": "the flight's episode number in the log (f16rl replay LOG --episode N) [-]",
             "task": "its task: validation task id, evaluation signal (1 doublet, 2 3211, 3 ramp, 4 sine), 0 none [-]"}
    for name in states.STATE_NAMES:
        notes[name] = f"{_MEANING[name]}, deviation from trim [{_UNIT[name]}]"
    top = ctx.tracked[0]
    notes["reward"] = f"-|{top}_ref[k+1] - {top}[k+1]|, the top layer's step reward [{_UNIT.get(top, '')}]"
    for i, layer in enumerate(ctx.layers):
        c_ref, c_err, c_act = layer_columns(ctx, i)
        unit = _UNIT.get(ctx.tracked[i], "")
        if i == 0:
            notes[c_ref] = f"{layer}'s reference of {ctx.tracked[i]} [{unit}]"
        notes[c_err] = f"{layer}'s error, {c_ref} - {ctx.tracked[i]} [{unit}]"
        if i + 1 < len(ctx.layers):
            below = ctx.tracked[i + 1]
            notes[c_act] = f"{layer}'s action: the {below} reference of {ctx.layers[i + 1]} [{_UNIT.get(below, '')}]"
        else:
            notes[c_act] = f"{layer}'s action: the elevator command [deg]"
    return {k: notes[k] for k in names if k in notes}


def column_units(ctx: ReplayContext, names) -> dict[str, str]:
    """The unit of each column (the channel metadata ``units``)."""
    fixed = {"t": "s", "T_cmd": "lbf", "delta_e_cmd": "deg", "reward": _UNIT.get(ctx.tracked[0], ""), "episode": "",
             "task": ""}
    out = {}
    for name in names:
        base = name[:-4] if name.endswith(("_ref", "_err")) else name
        out[name] = fixed.get(name, _UNIT.get(base, ""))
    return out


def legacy_names(ctx: ReplayContext, columns) -> dict[str, str | None]:
    """Column name of a series whose rows name their episode (formats 1-2, and 3.2) -> its
    format-3 name (None: a column that names the flight, or a redundant one: dropped). A
    format-3.2 series has format 3's names already, after ``episode`` and ``task``."""
    out: dict[str, str | None] = {"episode": None, "option": None}
    if "task" in columns and "t" in columns and list(columns).index("task") < list(columns).index("t"):
        out["task"] = None  # format 3.2's lead columns (schemas.SERIES_LEAD)
    for i, layer in enumerate(ctx.layers):
        f = field_name(layer)
        c_ref, c_err, c_act = layer_columns(ctx, i)
        out[f"{f}_ref"] = c_ref if i == 0 else None  # a lower layer's reference is the action above
        out[f"{f}_err"] = c_err
        out[f"{f}_action"] = c_act
    return {c: out.get(c, c) for c in columns}


def series_digest(columns, values) -> str:
    """The digest a log keeps of a series it does not store (log format 3.2: a paper run's
    run.mcap; the flight logs beside it hold the series): sha256 over each column's name, a NUL
    and its float64 little-endian bytes, in the given order, as ``"sha256:<hex>"``. ``values``:
    one array per column. Replay re-flies the episode and compares the digest of its own series
    (:func:`logged_series_digest`): the same bit-for-bit check as comparing stored columns."""
    h = hashlib.sha256()
    for name, v in zip(columns, values, strict=True):
        h.update(field_name(str(name)).encode() + b"\0")
        h.update(np.ascontiguousarray(v, dtype="<f8").tobytes())
    return "sha256:" + h.hexdigest()


def logged_series_digest(series: dict[str, np.ndarray], columns) -> str | None:
    """:func:`series_digest` of the columns a log's digest names, taken from a replayed
    ``series`` (build_series's); None if the replay lacks one of them."""
    by_field = {field_name(k): v for k, v in series.items()}
    if not all(field_name(str(c)) in by_field for c in columns):
        return None
    return series_digest(columns, [by_field[field_name(str(c))] for c in columns])
