"""The text of ``f16rl logs info``."""

from __future__ import annotations

import datetime as _dt
import json
from collections import Counter

from f16rl.recording.reader import open_log
from f16rl.recording.schemas import EPISODE_KINDS


def _fmt_ns(ns: int) -> str:
    return f"{ns / 1e9:.2f} s"


def _utc(ns: int) -> str:
    return _dt.datetime.fromtimestamp(ns / 1e9, _dt.timezone.utc).isoformat(timespec="seconds")


def describe(path) -> str:
    log = open_log(path)
    run = log.run
    lines = [f"log        {log.path}", f"run        {log.run_id}",
             f"format     {run.get('format_version', '?')}   created {run.get('created_utc', '?')}   "
             f"git {run.get('git_revision', '?')}"]
    if run.get("trim_digest"):
        lines.append(f"trim       {run['trim_digest']}")
    try:
        versions = json.loads(run.get("package_versions", "{}"))
        lines.append("packages   " + " ".join(f"{k}={v}" for k, v in versions.items()))
    except ValueError:
        pass
    status = log.end.get("status", "?") if log.end else "not closed"
    if log.recovered:
        status += f" (recovered from {log.recovered.get('source', '?')}"
        try:
            damaged = json.loads(log.recovered.get("damaged_records", "[]"))
        except ValueError:
            damaged = []
        if damaged:
            status += (f"; {len(damaged)} damaged record(s) skipped, episodes "
                       f"{log.recovered.get('lost_episodes', '?')} lost")
        status += ")"
    lines.append(f"status     {status}")
    origin = log.log_time_origin_ns
    if log.time_span_ns:
        a, b = log.time_span_ns
        lines.append(f"sim time   {_fmt_ns(a - origin)} .. {_fmt_ns(b - origin)} (episodes laid back to back)")
        if origin:
            days = (b - a) / 86400e9
            note = "; Foxglove opens at most ~94 days" if days > 90 else ""
            lines.append(f"log time   {_utc(a)} .. {_utc(b)} (run start + sim time, {days:.1f} days{note})")
    counts = log.counts()
    stages = list(dict.fromkeys(i["stage"] for i in log.infos))
    lines.append(f"episodes   {len(log.infos)} in {len(stages)} stage(s)")
    if stages:
        w = max(len(s) for s in stages)
        lines.append(f"  {'stage':<{w}}  " + "  ".join(f"{k:>10}" for k in EPISODE_KINDS) + "  samples   plant")
        for st in stages:
            infos = [i for i in log.infos if i["stage"] == st]
            plants = ",".join(sorted({i.get("plant", "?") for i in infos}))
            lines.append(f"  {st:<{w}}  " + "  ".join(f"{counts.get((st, k), 0):>10}" for k in EPISODE_KINDS)
                         + f"  {max(i.get('samples', 0) for i in infos):>8}  {plants}")
    topics = [t for t in log.series_topics if log.message_counts.get(t)]
    series = sum(log.message_counts[t] for t in topics)
    lines.append(f"series     {series} rows of 100 Hz data in {len(topics)} topic(s)")
    for t in topics:
        lines.append(f"  {t}  {log.message_counts[t]} rows")
    if log.events:
        kinds = Counter(e.get("kind", "?") for e in log.events)
        lines.append("events     " + ", ".join(f"{k} x{v}" for k, v in kinds.items()))
    lines.append(f"attachments {len(log.attachments)}")
    for a in log.attachments:
        lines.append(f"  {a.name}  {a.media_type}  {len(a.data)} bytes  at {_fmt_ns(a.log_time_ns - origin)}")
    return "\n".join(lines)
