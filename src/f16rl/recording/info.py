"""The text of ``f16rl logs info``."""

from __future__ import annotations

import datetime as _dt
import json
from collections import Counter

from f16rl.recording.reader import LogSummary, NoSummary, info_fields, open_log, read_summary, stage_table
from f16rl.recording.schemas import EPISODE_KINDS


def _utc(ns: int) -> str:
    return _dt.datetime.fromtimestamp(ns / 1e9, _dt.timezone.utc).isoformat(timespec="seconds")


def summary(path) -> dict:
    """What ``f16rl logs info`` shows, as a JSON-ready dict (``--json`` prints it). An indexed
    log (every log closed by its writer, and every recovered one) is read by its summary section
    and index (:func:`f16rl.recording.reader.read_summary`: seconds and one chunk in memory even
    for a log of GB); only a file without them (a killed run's, which open_log then refuses as
    truncated, or a format before 3) is read whole, and ``read`` says so."""
    try:
        log = read_summary(path)
        read = "summary and index"
    except NoSummary as exc:
        log = open_log(path)
        read = f"every record ({exc.reason})"
    run = log.run
    try:
        versions = json.loads(run.get("package_versions", "{}"))
    except ValueError:
        versions = None
    if log.recovered:
        try:
            damaged = json.loads(log.recovered.get("damaged_records", "[]"))
        except ValueError:
            damaged = []
        recovered = {"source": log.recovered.get("source"), "damaged_records": len(damaged),
                     "lost_episodes": log.recovered.get("lost_episodes"),
                     "lost_tail": log.recovered.get("lost_tail")}
    else:
        recovered = None
    origin = log.log_time_origin_ns
    span = None
    if log.time_span_ns:
        a, b = log.time_span_ns
        span = {"sim_time_s": [(a - origin) / 1e9, (b - origin) / 1e9], "log_time_ns": [a, b]}
        if origin:
            span["log_time_utc"] = [_utc(a), _utc(b)]
            span["days"] = (b - a) / 86400e9
    if isinstance(log, LogSummary):
        episodes, table, events = log.episodes, log.stages, log.event_kinds
    else:
        episodes, table = len(log.infos), stage_table(map(info_fields, log.infos))
        events = Counter(e.get("kind", "?") if isinstance(e.get("kind", "?"), str) else json.dumps(e["kind"])
                         for e in log.events)
    stages = [{"stage": st.stage, "episodes": {k: st.episodes.get(k, 0) for k in EPISODE_KINDS},
               "samples": st.samples, "plants": sorted(st.plants)} for st in table]
    topics = [t for t in log.series_topics if log.message_counts.get(t)]
    return {
        "log": str(log.path), "run_id": log.run_id, "format_version": run.get("format_version"),
        "created_utc": run.get("created_utc"), "git_revision": run.get("git_revision"),
        "trim_digest": run.get("trim_digest") or None, "package_versions": versions,
        "status": log.end.get("status") if log.end else "not closed", "recovered": recovered,
        "time_span": span, "episodes": episodes, "stages": stages,
        "series": {t: log.message_counts[t] for t in topics},
        "events": dict(events),
        "attachments": [{"name": a.name, "media_type": a.media_type, "bytes": a.size,
                         "sim_time_s": (a.log_time_ns - origin) / 1e9} for a in log.attachments],
        "read": read,
    }


def describe(path) -> str:
    """The text of ``f16rl logs info``, from :func:`summary`."""
    d = summary(path)
    lines = [f"log        {d['log']}", f"run        {d['run_id']}",
             f"format     {d['format_version'] or '?'}   created {d['created_utc'] or '?'}   "
             f"git {d['git_revision'] or '?'}"]
    if d["trim_digest"]:
        lines.append(f"trim       {d['trim_digest']}")
    if d["package_versions"] is not None:
        lines.append("packages   " + " ".join(f"{k}={v}" for k, v in d["package_versions"].items()))
    status = d["status"] or "?"
    rec = d["recovered"]
    if rec:
        status += f" (recovered from {rec['source'] or '?'}"
        if rec["damaged_records"]:
            status += f"; {rec['damaged_records']} damaged record(s) skipped"
            if rec["lost_episodes"] != "none":
                status += f", episodes {rec['lost_episodes'] or '?'} lost"
        if rec.get("lost_tail"):
            status += f"; lost the tail: {rec['lost_tail']}"
        status += ")"
    lines.append(f"status     {status}")
    span = d["time_span"]
    if span:
        a, b = span["sim_time_s"]
        lines.append(f"sim time   {a:.2f} s .. {b:.2f} s (episodes laid back to back)")
        if "days" in span:
            note = "; Foxglove opens at most ~94 days" if span["days"] > 90 else ""
            u0, u1 = span["log_time_utc"]
            lines.append(f"log time   {u0} .. {u1} (run start + sim time, {span['days']:.1f} days{note})")
    stages = d["stages"]
    lines.append(f"episodes   {d['episodes']} in {len(stages)} stage(s)")
    if stages:
        w = max(len(s["stage"]) for s in stages)
        lines.append(f"  {'stage':<{w}}  " + "  ".join(f"{k:>10}" for k in EPISODE_KINDS) + "  samples   plant")
        for s in stages:
            lines.append(f"  {s['stage']:<{w}}  " + "  ".join(f"{s['episodes'][k]:>10}" for k in EPISODE_KINDS)
                         + f"  {s['samples']:>8}  {','.join(s['plants'])}")
    series = d["series"]
    lines.append(f"series     {sum(series.values())} rows of 100 Hz data in {len(series)} topic(s)")
    for t, n in series.items():
        lines.append(f"  {t}  {n} rows")
    if d["events"]:
        lines.append("events     " + ", ".join(f"{k} x{v}" for k, v in d["events"].items()))
    lines.append(f"attachments {len(d['attachments'])}")
    for a in d["attachments"]:
        lines.append(f"  {a['name']}  {a['media_type']}  {a['bytes']} bytes  at {a['sim_time_s']:.2f} s")
    if d["read"].startswith("every record"):  # (an indexed log is read by its summary: not news)
        lines.append(f"read       {d['read']}")
    return "\n".join(lines)
