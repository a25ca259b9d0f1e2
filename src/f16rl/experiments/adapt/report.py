"""Logging, summary, figures and report.md of an ``f16rl adapt`` run."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from f16rl.experiments.adapt.summary import AdaptSummary
from f16rl.experiments.common.tables import md_lines
from f16rl.fileio import pyplot, save_figure, write_text_atomic
from f16rl.model import states

SUMMARY_FILE = "summary.json"
REPORT_FILE = "report.md"


# -- MCAP ------------------------------------------------------------------------------

def turn_log(recorder, config, strategy: str, layer, aircraft, lower: dict, stage: str):
    """A TrainingLog for one layer turn of an online learner, its context naming the
    aircraft's dynamics (on JSBSim TrainingLog names the plant stepper)."""
    if recorder is None:
        return None
    from f16rl.replay.training_log import TrainingLog

    log = TrainingLog(recorder, task=layer.task, strategy=strategy, config=config, seed=layer.seed,
                      model=aircraft.model, lower_policies=lower, stage=stage, plant=aircraft.cond.plant)
    d = aircraft.cond.dynamics
    dyn = (("elevator_effectiveness", d.elevator_effectiveness), ("cg_shift_in", d.cg_shift_in),
           ("mass_change_lb", d.mass_change_lb))
    log.context = replace(log.context, dynamics=dyn)
    return log


def log_validation(recorder, validation, stage: str, strategy: str, controller, seed: int, model) -> None:
    from f16rl.experiments.common.flight_log import log_validation as _log

    _log(recorder, validation, stage, strategy, controller, seed, model)


# -- figures ---------------------------------------------------------------------------

def _save(fig, path: Path) -> str:
    save_figure(fig, path)
    return path.name


def figures(out_dir: Path, s: AdaptSummary, curve, fresh_curve, v_before, v_after0, v_final, mid,
            trace_task: int) -> list[str]:
    plt = pyplot()
    out = []
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.step([p.samples for p in curve], [p.score for p in curve], where="post", marker="o", ms=3,
            label=f"{s.controller} adapting (from trained Q)")
    if fresh_curve:
        ax.step([p.samples for p in fresh_curve], [p.score for p in fresh_curve], where="post", marker="s", ms=3,
                label="fresh agent (empty Q)")
    ax.axhline(s.score_before, color="k", ls="--", lw=1, label=f"before the change ({s.score_before:.1f})")
    ax.axhline(s.recovery_target, color="tab:green", ls=":", lw=1, label="within 5 % of before")
    # the fresh agent usually starts far below the adapting one: keep both in view
    lo = min([p.score for p in curve] + [p.score for p in fresh_curve or ()] + [s.score_before])
    ax.set_ylim(lo - 0.05 * abs(lo) - 2.0, 2.0)
    ax.set_xlabel("online samples after the change")
    ax.set_ylabel("validation score (mean of 6 tasks, Eq. 10 %)")
    ax.set_title(f"Recovery: {s.scenario['name']} ({s.after_text})", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out.append(_save(fig, out_dir / "fig_recovery.png"))

    flights = [("before the change", v_before), ("right after", v_after0), ("after online learning", v_final)]
    if mid is not None:
        flights.append((f"change hits at t = {s.scenario['at_time_s']:g} s", mid))
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for label, v in flights:
        r = next((r for r in v.results if r.task.id == trace_task), None)
        if r is None:
            continue
        f = r.flight
        t = f.t_s + states.DT_S
        axes[0].plot(t, f.x_next[:, states.H], lw=1, label=f"{label} ({r.score:.1f})")
        axes[1].plot(t, f.x_next[:, states.Q], lw=0.8)
        axes[2].plot(f.t_s, f.u[:, states.DELTA_E_CMD], lw=0.8)
    ref = next(r for r in v_before.results if r.task.id == trace_task).reference_m
    axes[0].plot(np.arange(ref.size) * states.DT_S, ref, "k--", lw=1, label="reference")
    axes[0].set_ylabel("h - h_trim [m]")
    axes[1].set_ylabel("q [deg/s]")
    axes[2].set_ylabel("delta_e_cmd [deg]")
    axes[2].set_xlabel("t [s]")
    for a in axes:
        a.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Validation test {trace_task}: {s.controller}, {s.scenario['name']}", fontsize=10)
    fig.tight_layout()
    out.append(_save(fig, out_dir / f"fig_traces_test{trace_task}.png"))
    return out


# -- report ----------------------------------------------------------------------------

def _samples(n) -> str:
    return "not recovered within the cap" if n is None else f"{n:,}"


def report_text(s: AdaptSummary) -> str:
    sc = s.scenario
    st = s.settings
    lines = [
        f"# Adaptation: {sc['name']} — {s.controller}",
        "",
        f"{sc['description']}",
        "",
        f"- trained controller: `{s.from_run}` ({', '.join(f'{k}: {v}' for k, v in s.stages.items())})",
        f"- before: {s.before_text}; after: {s.after_text}",
        "- changes: " + "; ".join(f"{c['change']} " + ", ".join(f"{k}={v}" for k, v in c.items() if k != "change")
                                    for c in sc["changes"]),
        f"- change at {s.change_at_samples:,} online samples; learning layers: "
        f"{', '.join(st['layers']) or 'all'}, order {st.get('order', 'bottom-up')}; {st['round_samples']:,} samples "
        f"per layer turn; seed {st['seed']}",
        f"- caps: {s.cap:,} samples adapting, {s.fresh_cap:,} fresh",
        "",
        "## Result",
        "",
        *md_lines([None, "score (Eq. 10 %, mean of 6 tasks)"],
                  [["before the change", f"{s.score_before:.2f}"],
                   ["right after the change", f"{s.score_right_after:.2f}"],
                   [f"after {s.samples_online:,} online samples"
                    + ("" if s.steps_online in (None, s.samples_online) else f" ({s.steps_online:,} plant steps)"),
                    f"{s.score_final:.2f}"],
                   ["best on the recovery curve", f"{s.score_best:.2f}"]], "lr"),
        "",
        f"- recovery target (within 5 % of before): {s.recovery_target:.2f}",
        f"- samples to get back within 5 %: **{_samples(s.samples_to_recover)}**",
        f"- share of the lost score regained at the end: {100 * s.recovered_fraction_final:.0f} %"
        f" (90 % regained after: {_samples(s.samples_to_90pct_recovered)})",
    ]
    if s.fresh_curve:
        fs = s.fresh_samples_to_target
        lines.append("- fresh agent (empty Q-tables, same schedule) on the changed plant: "
                     + (f"reached the target after **{fs:,}** samples" if fs is not None
                        else f"**did not reach the target within {s.fresh_cap:,} samples** "
                             f"(best {s.fresh_best_score:.2f})"))
        lines.append(f"- adapting faster than fresh: {s.faster_than_fresh}")
    if s.classical_before is not None:
        lines.append(f"- the classical cascade (f16rl.classical, fixed, no learning): {s.classical_before:.2f} before, "
                     f"{s.classical_after:.2f} after the change")
    lines.append(f"- lowest point of the recovery curve: {s.score_worst:.2f} (right after the change "
                 f"{s.score_right_after:.2f})")
    if s.heldout_before is not None:
        lines.append(f"- held-out tasks (never used by the online rule): {s.heldout_before:.2f} before, "
                     f"{s.heldout_right_after:.2f} right after, {s.heldout_final:.2f} at the end "
                     f"({100 * s.heldout_recovered_fraction:.0f} % of the loss regained)")
    if s.safe:
        deployed = sum(1 for g in s.gates if g["deployed"])
        lines.append(f"- online rule: safe (a layer's new policy flies only if the whole controller flies the "
                     f"altitude evaluation signals and the six tasks at least as well, so the curve above never "
                     f"falls; the held-out line is the honest one); {deployed} of {len(s.gates)} candidates "
                     f"deployed; the flying controller on the altitude signals: {s.flying_signals_right_after:.2f} "
                     f"right after the change, {s.flying_signals_final:.2f} at the end")
    else:
        lines.append("- online rule: unsafe (every layer deploys the best policy on its own evaluation signals)")
    if s.yardsticks:
        lines += ["", "## Yardsticks on the changed aircraft (same plant, same tasks)", ""]
        rows = [["adapting controller (right after -> end)", f"{s.score_right_after:.2f} -> {s.score_final:.2f}",
                 "-" if s.heldout_final is None else f"{s.heldout_right_after:.2f} -> {s.heldout_final:.2f}", ""]]
        for y in s.yardsticks:
            t, h = s.gap_shares(y["name"])
            share = " / ".join("-" if v is None else f"{100 * v:.0f} %" for v in (t, h))
            rows.append([y["name"], "-" if y["tuning"] is None else f"{y['tuning']:.2f}",
                         "-" if y["heldout"] is None else f"{y['heldout']:.2f}", share if y["tuning"] is not None
                         else y["note"]])
        lines += md_lines(["", "six tasks", "held-out tasks", "gap closed by the end (six / held-out)"], rows, "lrrl")
        lines += ["", "Gap closed: the share of the gap between the adapting controller's score right after the "
                  "change and the yardstick's that it closed by the end (100 %: as good as the yardstick; '-': "
                  "the yardstick is no better than right after, nothing to close).", ""]
    if s.exploration:
        lines += ["", "## Exploration cost (the learning flights, not the flying controller)", ""]
        lines += md_lines(["layer", "training episodes", "left the envelope", "mean error (% of the layer's domain)"],
                          [[task, f"{c['episodes']:,}", f"{c['exits']:,}", f"{c['mean_error_pct']:.1f}"]
                           for task, c in s.exploration.items()], "lrrr")
    lines += ["", "## Per task", ""]
    lines += md_lines(["task", "before", "right after"],
                      [[i, f"{b:.2f}", f"{a:.2f}"]
                       for i, (b, a) in enumerate(zip(s.score_before_tasks, s.score_right_after_tasks), 1)], "lrr")
    lines += ["", "## Recovery curve", ""]
    lines += md_lines(["samples", "layer turn", "score", "held-out tasks"],
                      [[f"{p.samples:,}", p.layer or "-", f"{p.score:.2f}",
                        "-" if p.heldout_score is None else f"{p.heldout_score:.2f}"] for p in s.curve], "rlrr")
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in s.figures]
    lines += ["", f"Wall time {s.wall_time_s:.1f} s. Every episode, evaluation and the change event are in "
              "`run.mcap` (`f16rl logs` reads it); `summary.json` holds these numbers.", ""]
    return "\n".join(lines)


def write_outputs(out_dir: Path, summary: AdaptSummary) -> None:
    summary.write(out_dir / SUMMARY_FILE)
    text = report_text(summary)
    write_text_atomic(out_dir / REPORT_FILE, text)
