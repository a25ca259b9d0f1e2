"""An adaptation study over the seeds of a multi-seed paper run, one Dask task per seed.

``f16rl adapt --from <multi-seed paper run> --seeds 10-19 --scenario to-jsbsim`` is the thesis's
two-phase case (learn offline on the simple model, then keep improving online on the airframe):
each seed's protocol-trained controller (its seed folder of the paper run) keeps learning online
after the change with online stream seed K, as ``f16rl adapt --from <seed folder> --seed K``
would, and writes its own study folder; this module then reads their summaries and reports,
over the seeds, the held-out score right after the change and at the end, their paired
difference with its 95 % t interval (scipy), and the yardsticks beside them. A seed's study
depends on its folder and its seed only, so one worker and two give the same numbers.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from f16rl.errors import ConfigError

#: the multi-seed adaptation folder's files
SEEDS_FILE, REPORT_FILE = "adapt_seeds.json", "report.md"


def seed_folders(multi_dir: Path, seeds: tuple[int, ...]) -> dict[int, Path]:
    """seed -> its paper run folder inside the multi-seed run ``multi_dir`` (ConfigError if
    ``multi_dir`` is no multi-seed paper run or lacks a seed)."""
    from f16rl.experiments.paper.seeds import MULTI_FILE

    doc_path = multi_dir / MULTI_FILE
    if not doc_path.is_file():
        raise ConfigError(f"--seeds needs --from a multi-seed paper run (`f16rl paper --seeds`); {multi_dir} has no "
                          f"{MULTI_FILE}")
    runs = json.loads(doc_path.read_text()).get("runs", {})
    missing = [k for k in seeds if str(k) not in runs or not (multi_dir / runs[str(k)]).is_dir()]
    if missing:
        raise ConfigError(f"{multi_dir} has no seed {missing[0]} (it has {', '.join(sorted(runs, key=int))})")
    return {k: multi_dir / runs[str(k)] for k in seeds}


def adapt_seed(run_dir: str, controller: str, scenario_name: str, scenarios_file: str | None, settings: dict,
               out_dir: str) -> dict:
    """One Dask task: the whole study of one seed (experiments.adapt.study.run_adaptation);
    returns its summary (summary.json's content)."""
    from f16rl.experiments.adapt import study
    from f16rl.experiments.adapt.scenarios import get_scenario
    from f16rl.experiments.paper.controllers import load_controller

    trained = load_controller(Path(run_dir), controller)
    scenario = get_scenario(scenario_name, scenarios_file)
    s = study.run_adaptation(trained, scenario, study.AdaptSettings(**settings), Path(out_dir))
    return s.to_json()


def run_seeds(multi_dir: Path, seeds: tuple[int, ...], controller: str, scenario_name: str,
              scenarios_file: str | None, settings, out_dir: Path, client, stream=None) -> dict:
    """Every seed's study as a Dask task on ``client``, then the report over them in ``out_dir``."""
    folders = seed_folders(multi_dir, seeds)
    base = {k: v for k, v in asdict(settings).items() if k != "seed"}
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    futures = {k: client.submit(adapt_seed, str(folders[k]), controller, scenario_name, scenarios_file,
                                {**base, "seed": k}, str(out_dir / f"seed{k}"), key=f"adapt-seed-{k}-{out_dir.name}",
                                pure=False) for k in seeds}
    summaries = {}
    for k, f in futures.items():
        summaries[k] = f.result()
        if stream is not None:
            s = summaries[k]
            print(f"[adapt] seed {k}: held-out {s['heldout_right_after']:.2f} -> {s['heldout_final']:.2f} "
                  f"({time.perf_counter() - t0:.0f} s so far)", file=stream, flush=True)
    doc = aggregate(summaries, multi_dir, controller, scenario_name, time.perf_counter() - t0,
                    getattr(client, "f16rl_engine", "Dask"))
    from f16rl.fileio import write_json_atomic, write_text_atomic

    write_json_atomic(out_dir / SEEDS_FILE, doc)
    write_text_atomic(out_dir / REPORT_FILE, report_text(doc))
    return doc


def paired(after: list[float], end: list[float]) -> dict:
    """The paired difference end - after over the seeds: mean, its 95 % t interval
    (common.seedstats, the project's one rule for a number over seeds) and the p of the two-sided
    paired t test (scipy); no interval for n < 2 or no spread."""
    from scipy import stats

    from f16rl.experiments.common.seedstats import seed_stats

    d = seed_stats(np.asarray(end, float) - np.asarray(after, float))
    out = {"n": d.n, "mean": d.mean, "ci95": None, "p": None}
    if d.n >= 2 and d.std > 0:
        out["ci95"] = [d.ci_low, d.ci_high]
        out["p"] = float(stats.ttest_rel(end, after).pvalue)
    return out


def aggregate(summaries: dict[int, dict], multi_dir: Path, controller: str, scenario: str, wall_s: float,
              engine: str) -> dict:
    seeds = sorted(summaries)
    rows = []
    for k in seeds:
        s = summaries[k]
        ys = {y["name"].split(" (")[0]: y for y in s.get("yardsticks", [])}
        rows.append({"seed": k, "tuning_before": s["score_before"], "tuning_right_after": s["score_right_after"],
                     "tuning_final": s["score_final"], "heldout_before": s["heldout_before"],
                     "heldout_right_after": s["heldout_right_after"], "heldout_final": s["heldout_final"],
                     "samples_online": s["samples_online"], "steps_online": s.get("steps_online"),
                     "wall_time_s": s["wall_time_s"],
                     "yardsticks": {n: {"tuning": y["tuning"], "heldout": y["heldout"]} for n, y in ys.items()}})
    return {"kind": "adapt-seeds", "from": str(multi_dir), "controller": controller, "scenario": scenario,
            "seeds": seeds, "engine": engine, "wall_time_s": wall_s, "rows": rows,
            "heldout_change": paired([r["heldout_right_after"] for r in rows], [r["heldout_final"] for r in rows]),
            "tuning_change": paired([r["tuning_right_after"] for r in rows], [r["tuning_final"] for r in rows])}


def _f(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def report_text(doc: dict) -> str:
    from f16rl.experiments.common.seedstats import seed_stats
    from f16rl.experiments.common.tables import md_lines

    rows = doc["rows"]
    names = sorted({n for r in rows for n in r["yardsticks"]})
    h = doc["heldout_change"]
    lines = [f"# Adaptation over seeds: {doc['scenario']} — {doc['controller']}", "",
             f"From `{doc['from']}`, seeds {', '.join(map(str, doc['seeds']))}; {doc['engine']}, "
             f"{doc['wall_time_s']:.0f} s wall. Each seed's study is in `seed<K>/` (its report.md, summary.json, "
             "run.mcap). Scores: Eq. 10 means (closer to 0 is better); the held-out tasks are never used by the "
             "online rule.", "",
             "| seed | held-out: right after | end | six tasks: right after | end | online samples | plant steps | "
             "wall s | " + " | ".join(f"{n} (held-out)" for n in names) + " |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|" + "---:|" * len(names)]
    for r in rows:
        lines.append(f"| {r['seed']} | {_f(r['heldout_right_after'])} | {_f(r['heldout_final'])} | "
                     f"{_f(r['tuning_right_after'])} | {_f(r['tuning_final'])} | {r['samples_online']:,} | "
                     f"{'-' if r['steps_online'] is None else format(r['steps_online'], ',')} | "
                     f"{r['wall_time_s']:.0f} | "
                     + " | ".join(_f(r["yardsticks"].get(n, {}).get("heldout")) for n in names) + " |")
    ci = "no interval (fewer than 2 seeds or no spread)" if h["ci95"] is None else \
        f"95 % CI [{h['ci95'][0]:.2f}, {h['ci95'][1]:.2f}], paired t test p = {h['p']:.3g}"
    verdict = ("improved" if h["ci95"] is not None and h["ci95"][0] > 0 else
               "got worse" if h["ci95"] is not None and h["ci95"][1] < 0 else "not decidable with these seeds")
    lines += ["", f"Held-out change by online learning (end - right after, over {h['n']} seeds): mean "
              f"{h['mean']:+.2f}, {ci}: **{verdict}**."]
    t = doc["tuning_change"]
    if t["ci95"] is not None:
        lines.append(f"On the six tuning tasks, which the safe rule judges by (so not evidence of learning): mean "
                     f"{t['mean']:+.2f}, 95 % CI [{t['ci95'][0]:.2f}, {t['ci95'][1]:.2f}].")
    lines.append("")
    means = [("held-out right after", [r["heldout_right_after"] for r in rows]),
             ("held-out at the end", [r["heldout_final"] for r in rows])]
    means += [(f"{n}, held-out", [r["yardsticks"].get(n, {}).get("heldout") for r in rows]) for n in names]
    lines += md_lines(["", "mean over the seeds"], [[name, _f(seed_stats(v).mean)] for name, v in means], "lr")
    return "\n".join(lines) + "\n"
