"""Logging, heat maps, tables and report.md of an ``f16rl validate`` run
(:mod:`f16rl.experiments.envelope.study`)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from f16rl.experiments.common.tables import md_lines, write_csv
from f16rl.experiments.envelope.study import GRID, EnvelopeResult, PointRow
from f16rl.fileio import pyplot, save_figure, write_json_atomic, write_text_atomic
from f16rl.model import states
from f16rl.plants.registry import JSBSIM, LINEAR

REPORT_FILE = "report.md"
CSV_FILE = "envelope.csv"
SUMMARY_FILE = "summary.json"
SWEEP_FIGURE = "sweep.png"
TRIM_DIR = "trims"
#: the states whose differences report.md tabulates (the CSV and summary.json hold all nine)
REPORT_STATES = ("h", "V", "alpha", "q", "gamma")


def heatmap_name(controller: str) -> str:
    return f"heatmap_{controller}.png"


def figure_names(res: EnvelopeResult) -> list[str]:
    """The figures :func:`write_outputs` draws for ``res``: a heat map per controller with a
    trimmed grid point, the sweep figure if there was a sweep (``--scales none``: none)."""
    names = [heatmap_name(c) for c in res.controllers
             if any(r.trimmed for r in res.grid if r.controller == c)]
    return names + ([SWEEP_FIGURE] if res.sweep else [])


# -- MCAP ------------------------------------------------------------------------------

def stage_name(kind: str, point: tuple[float, float], scale: float, plant: str, controller: str) -> str:
    where = f"h{point[0]:g}ft_v{point[1]:g}fps" + ("" if kind == GRID else f"_x{scale:g}")
    return f"validate/{kind}/{where}/{plant}/{controller}"


def trim_file(out_dir: Path, op, aircraft: str = JSBSIM) -> Path:
    """The trim file of ``op`` in the run folder (written once), so that ``f16rl replay``
    rebuilds the nonlinear plant of a logged flight at its own trim."""
    from f16rl.aircraft.operating import trim_data, trim_name

    name = trim_name(op.condition)
    if aircraft != JSBSIM:
        name = f"{aircraft.replace('-', '_')}_{name}"
    path = out_dir / TRIM_DIR / f"{name}.json"
    if not path.exists():
        if aircraft == JSBSIM:
            write_json_atomic(path, trim_data(op, name))
        else:
            from f16rl.plants import stevens_lewis

            t = stevens_lewis.trim(op.condition.altitude_ft, op.condition.speed_fps)
            write_json_atomic(path, stevens_lewis.trim_data(name, t, op.linear_model))
    return path


def log_pair(recorder, out_dir: Path, kind: str, point, scale: float, op, flown, pair, seed: int,
             linear_delay_steps: int, aircraft: str = JSBSIM, linear_rate_limit_deg_s: float = 0.0) -> None:
    """Both flights of a pair as ``validation`` episodes with series: the nonlinear ones with the
    point's trim file as plant option, the linear ones with their model (both replayable)."""
    from f16rl.experiments.common.flight_log import log_validation

    trim_path = str(trim_file(out_dir, op, aircraft).resolve())
    log_validation(recorder, pair.nonlinear, stage_name(kind, point, scale, aircraft, flown.name), flown.strategy,
                   flown.controller, seed, plant_options={"trim": trim_path})
    linear_options = {"input_delay_steps": int(linear_delay_steps)}
    if linear_rate_limit_deg_s:  # (absent when none: such logs read as before)
        linear_options["elevator_rate_limit_deg_s"] = float(linear_rate_limit_deg_s)
    log_validation(recorder, pair.linear, stage_name(kind, point, scale, LINEAR, flown.name), flown.strategy,
                   flown.controller, seed, model=op.linear_model, plant_options=linear_options)


# -- tables ------------------------------------------------------------------------------

def _fmt(v: float, spec: str = ".2f") -> str:
    return "-" if v is None or not math.isfinite(v) else format(v, spec)


def _exits(row: PointRow, linear: bool = False) -> str:
    ex = row.exits_linear if linear else row.exits_nonlinear
    return ", ".join(e.describe() for e in ex) or "none"


def csv_rows(res: EnvelopeResult) -> tuple[list[str], list[list]]:
    header = ["kind", "controller", "altitude_ft", "speed_fps", "scale", "trimmed", "note", "alpha_trim_deg",
              "elevator_trim_deg", "mach", "score_jsbsim", "score_linear", "score_gap", "exits_jsbsim",
              "exits_linear", "unpredicted_exits", "steps_jsbsim", "steps_linear"]
    for name, unit in zip(states.STATE_NAMES, states.STATE_UNITS):
        u = unit.replace("/", "p")
        header += [f"{name}_max_abs_diff_{u}", f"{name}_rms_diff_{u}", f"{name}_max_diff_pct", f"{name}_rms_diff_pct"]
    rows = []
    for r in res.grid + res.sweep:
        row = [r.kind, r.controller, r.altitude_ft, r.speed_fps, r.scale, r.trimmed, r.note, r.alpha_trim_deg,
               r.elevator_trim_deg, r.mach, r.score_nonlinear, r.score_linear, r.score_gap,
               " ".join(e.describe() for e in r.exits_nonlinear), " ".join(e.describe() for e in r.exits_linear),
               " ".join(e.describe() for e in r.unpredicted_exits), r.steps_nonlinear, r.steps_linear]
        for name in states.STATE_NAMES:
            e = r.error(name)
            row += [None] * 4 if e is None else [e.max_abs, e.rms, e.max_pct, e.rms_pct]
        rows.append([None if isinstance(v, float) and not math.isfinite(v) else v for v in row])
    return header, rows


def _diff_cells(r: PointRow) -> list[str]:
    out = []
    for name in REPORT_STATES:
        e = r.error(name)
        out.append("-" if e is None else f"{e.max_abs:.3g} / {e.rms:.3g}")
    return out


def _table(rows: list[PointRow], first: str) -> list[str]:
    units = dict(zip(states.STATE_NAMES, states.STATE_UNITS))
    head = ["controller", first, "alpha trim [deg]", "score JSBSim", "score linear", "gap",
            "envelope exits JSBSim", "exits linear"] + [f"d{n} max / RMS [{units[n]}]" for n in REPORT_STATES]
    cells = []
    for r in rows:
        where = (f"{r.altitude_ft:g} ft, {r.speed_fps:g} ft/s" if first.startswith("trim")
                 else f"x{r.scale:g}")
        if not r.trimmed:  # listed once above the table; the CSV keeps a row per controller
            continue
        row = [r.controller, where, _fmt(r.alpha_trim_deg), _fmt(r.score_nonlinear), _fmt(r.score_linear),
               _fmt(r.score_gap, "+.2f"), _exits(r), _exits(r, linear=True)] + _diff_cells(r)
        cells.append(row)
    return md_lines(head, cells)


# -- figures ------------------------------------------------------------------------------

def heatmap(res: EnvelopeResult, controller: str, path: Path, design: tuple[float, float] | None) -> Path:
    """Two panels over the grid: the JSBSim score and the linear prediction's max |dh|; cells
    name an envelope exit; untrimmable cells are grey."""
    plt = pyplot()
    alts, speeds = res.settings.altitudes_ft, res.settings.speeds_fps
    rows = {(r.altitude_ft, r.speed_fps): r for r in res.grid if r.controller == controller}
    score = np.full((len(alts), len(speeds)), np.nan)
    dh = np.full_like(score, np.nan)
    for i, h in enumerate(alts):
        for j, v in enumerate(speeds):
            r = rows.get((h, v))
            if r is not None and r.trimmed:
                score[i, j] = r.score_nonlinear
                e = r.error("h")
                dh[i, j] = e.max_abs if e is not None else np.nan
    fig, axes = plt.subplots(1, 2, figsize=(5.2 + 1.1 * len(speeds), 1.2 + 0.75 * len(alts) + 1.6), squeeze=False)
    panels = ((score, "score on JSBSim (Eq. 10, % of 250 m)", "viridis", ".1f"),
              (dh, "linear prediction: max |h_jsbsim - h_linear| [m]", "magma_r", ".3g"))
    for ax, (data, title, cmap, spec) in zip(axes[0], panels):
        cm = plt.get_cmap(cmap).with_extremes(bad="0.85")
        im = ax.imshow(np.ma.masked_invalid(data), origin="lower", cmap=cm, aspect="auto")
        fig.colorbar(im, ax=ax, shrink=0.85)
        for i, h in enumerate(alts):
            for j, v in enumerate(speeds):
                r = rows.get((h, v))
                if r is None:
                    continue
                if not r.trimmed:
                    text = "no trim"
                else:
                    text = format(data[i, j], spec)
                    if r.exits_nonlinear:
                        text += "\nexit " + ",".join(sorted({e.reason for e in r.exits_nonlinear}))
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.6))
        if design is not None and design[0] in alts and design[1] in speeds:
            i, j = alts.index(design[0]), speeds.index(design[1])
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="red", lw=2))
        ax.set_xticks(range(len(speeds)), [f"{v:g}" for v in speeds])
        ax.set_yticks(range(len(alts)), [f"{h:g}" for h in alts])
        ax.set_xlabel("trim speed [ft/s]")
        ax.set_ylabel("trim altitude [ft]")
        ax.set_title(title, fontsize=9)
    fig.suptitle(f"{controller}: tasks {','.join(map(str, res.tasks))} at each trim "
                 "(red: the training trim)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def sweep_figure(res: EnvelopeResult, path: Path) -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.2))
    for k, name in enumerate(res.controllers):
        rows = [r for r in res.sweep if r.controller == name]
        if not rows:
            continue
        c = f"C{k}"
        x = [r.scale for r in rows]
        ax.plot(x, [r.score_nonlinear for r in rows], "-o", color=c, ms=4, label=f"{name} JSBSim")
        ax.plot(x, [r.score_linear for r in rows], "--", color=c, lw=1, label=f"{name} linear")
        first = res.first_exit(name)
        if first is not None:
            ax.plot([first.scale], [first.score_nonlinear], "x", color=c, ms=12, mew=2)
            ax.annotate(",".join(sorted({e.reason for e in first.exits_nonlinear})),
                        (first.scale, first.score_nonlinear), fontsize=7, xytext=(4, 4), textcoords="offset points")
    h, v = res.settings.sweep_at
    ax.set_xlabel("task amplitude scale")
    ax.set_ylabel("score (Eq. 10):\n\u2212mean |h error| over the tasks, % of 250 m")
    ax.set_title(f"amplitude sweep at {h:g} ft, {v:g} ft/s (x: first envelope exit on JSBSim)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)  # off the data
    fig.tight_layout()
    return save_figure(fig, path)


# -- report ------------------------------------------------------------------------------

def summary(res: EnvelopeResult, meta: dict) -> dict:
    sweep = {}
    for name in res.controllers:
        flown = [r.scale for r in res.sweep if r.controller == name]
        first = res.first_exit(name)
        sweep[name] = {"scales_flown": flown,
                       "first_exit": None if first is None else {
                           "scale": first.scale, "exits": [e.__dict__ for e in first.exits_nonlinear],
                           "linear_predicted_exit": bool(first.exits_linear)}}
    s = res.settings
    return {**meta, "controllers": list(res.controllers), "tasks": list(res.tasks),
            "grid": {"altitudes_ft": list(s.altitudes_ft), "speeds_fps": list(s.speeds_fps)},
            "scales": list(s.scales), "sweep_at": {"altitude_ft": s.sweep_at[0], "speed_fps": s.sweep_at[1]},
            "linear_input_delay_steps": s.linear_delay_steps, "untrimmable": res.untrimmable,
            **({} if s.aircraft == JSBSIM and not s.linear_rate_limit_deg_s else
               {"aircraft": s.aircraft, "linear_rate_limit_deg_s": s.linear_rate_limit_deg_s}),
            "sweep": sweep, "grid_wall_time_s": res.grid_wall_time_s, "sweep_wall_time_s": res.sweep_wall_time_s,
            "steps": res.steps, "rows": [r.as_dict() for r in res.grid + res.sweep]}


def report_text(res: EnvelopeResult, meta: dict, figures: list[str] | None = None) -> str:
    """report.md; it links only the figures in ``figures`` (the files written; default: those
    :func:`figure_names` says :func:`write_outputs` writes)."""
    figures = figure_names(res) if figures is None else list(figures)
    s = res.settings
    n_points = len(s.grid)
    lines = [
        f"# Validation across the envelope: {meta.get('run_id', '')}",
        "",
        f"Controllers of `{meta.get('from_run', '?')}` and the classical cascade flown on the "
        f"{'JSBSim' if s.aircraft == JSBSIM else s.aircraft} plant away from "
        f"the training trim, each flight beside the linear model's prediction of the same closed loop (the model "
        f"linearised at that trim, flown by the same controller, input delay {s.linear_delay_steps} step(s)"
        + (f", elevator rate limit {s.linear_rate_limit_deg_s:g} deg/s" if s.linear_rate_limit_deg_s else "")
        + f"). Tasks: {meta.get('task_set', 'tuning')} set, {', '.join(map(str, res.tasks))}.",
        "",
        *([f"Aircraft: **{s.aircraft}**, the thesis's own Stevens & Lewis F-16 (docs/stevens-lewis-f16.md): every "
           "'JSBSim' column below is that aircraft's nonlinear plant, trimmed and linearised by its own model at "
           "each point.", ""] if s.aircraft != JSBSIM else []),
        "- The learned controllers act on deviations from the trim they fly at: at a new trim point the tables "
        "learned on deviations from 15000 ft / 500 ft/s fly deviations from the new trim. The classical cascade "
        "keeps its gains (designed at the training trim, no gain scheduling).",
        "- Score: Eq. 10 mean over the tasks, % of 250 m (0 = perfect; a flight that leaves the envelope counts "
        "its unflown steps at the full domain). Gap = JSBSim score - linear score.",
        "- Envelope exits: task:reason@time. d<state>: max / RMS of x_jsbsim - x_linear over the samples both "
        "plants flew, pooled over the tasks (all nine states, and % of the JSBSim peak: envelope.csv).",
        "",
        f"Grid: {len(s.altitudes_ft)} altitudes x {len(s.speeds_fps)} speeds = {n_points} points "
        f"({len(res.untrimmable)} untrimmable), {res.grid_wall_time_s:.1f} s; amplitude sweep at "
        f"{s.sweep_at[0]:g} ft, {s.sweep_at[1]:g} ft/s over scales {', '.join(f'{x:g}' for x in s.scales)}, "
        f"{res.sweep_wall_time_s:.1f} s; {res.steps} plant steps in all.",
        "",
        "## Grid of trim points",
        "",
    ]
    if res.untrimmable:
        lines += ["Untrimmable (skipped):", ""]
        lines += [f"- {u['altitude_ft']:g} ft, {u['speed_fps']:g} ft/s: {u['reason']}" for u in res.untrimmable]
        lines.append("")
    lines += ["Envelope exits on JSBSim that the linear prediction did not have (task:reason@time):", ""]
    for name in res.controllers:
        missed = [f"{r.altitude_ft:g} ft, {r.speed_fps:g} ft/s ({', '.join(e.describe() for e in r.unpredicted_exits)})"
                  for r in res.grid if r.controller == name and r.unpredicted_exits]
        lines.append(f"- {name}: {'; '.join(missed) if missed else 'none'}")
    lines.append("")
    lines += _table(res.grid, "trim point")
    maps = [f"![{c}]({heatmap_name(c)})" for c in res.controllers if heatmap_name(c) in figures]
    lines += [""] + ([" ".join(maps), ""] if maps else []) + ["## Amplitude sweep", ""]
    if not res.sweep:
        lines += ["No amplitude sweep was flown" + ("" if s.scales else " (--scales none)") + ".", ""]
    for name in res.controllers if res.sweep else ():
        first = res.first_exit(name)
        flown = [r.scale for r in res.sweep if r.controller == name]
        if first is None:
            top = f"x{flown[-1]:g}" if flown else "-"
            lines.append(f"- {name}: no envelope exit on JSBSim up to {top}")
        else:
            pred = ("the linear prediction did not leave the envelope" if not first.exits_linear
                    else f"the linear prediction: {_exits(first, linear=True)}")
            lines.append(f"- {name}: first envelope exit at x{first.scale:g}: {_exits(first)} ({pred}); "
                         "the sweep stopped there")
    if res.sweep:
        lines += [""] + _table(res.sweep, "scale")
    if SWEEP_FIGURE in figures:
        lines += ["", f"![sweep]({SWEEP_FIGURE})"]
    lines.append("")
    return "\n".join(lines)


def write_outputs(out_dir: Path, res: EnvelopeResult, meta: dict, design: tuple[float, float] | None) -> dict:
    """Heat maps, sweep figure, envelope.csv, summary.json and report.md; returns the summary."""
    figures = []
    for name in figure_names(res):
        if name == SWEEP_FIGURE:
            figures.append(sweep_figure(res, out_dir / SWEEP_FIGURE).name)
        else:
            c = next(c for c in res.controllers if heatmap_name(c) == name)
            figures.append(heatmap(res, c, out_dir / name, design).name)
    header, rows = csv_rows(res)
    write_csv(out_dir / CSV_FILE, header, rows)
    files = figures + [CSV_FILE, SUMMARY_FILE, REPORT_FILE]
    doc = summary(res, {**meta, "files": files})
    write_json_atomic(out_dir / SUMMARY_FILE, doc)
    write_text_atomic(out_dir / REPORT_FILE, report_text(res, meta, figures))
    return doc
