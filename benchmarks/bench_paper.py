"""CPU time of one seed of the full `f16rl paper` protocol, as a user runs it (training on the
linear plant, validation on both plants, every table, figure, report and MCAP log it writes;
--no-jsbsim: validate on the linear plant only; --no-record: no MCAP log), and the share of each
part of it.

Run: python benchmarks/bench_paper.py [--repeats 3] [--no-warmup] [--quick] [--no-record] [--no-jsbsim]
[--out /tmp/bench_paper]

The parts are measured by CPU-time counters around the functions that do them, each second
counted once, by the innermost part it is in:
  training       the kernels' training batches (Learner.run_batch)
  evaluations    the protocol's evaluations every 12 000 samples: the greedy policy, the four
                 evaluation signals flown, the schedule statistics (Learner.evaluate and the rest)
  held-out       the held-out curves (samples to a score): the best policy so far on the held-out tasks
  validation     the validation flights of every controller on both plants (validate.validate,
                 without its logging and figures)
  logging        everything the MCAP logs cost (TrainingLog, Recorder)
  figures        matplotlib drawing and saving (Figure.savefig, pyplot.subplots)
  report         the report, its tables and claims (write_report, without its figures)
  other          the rest (stage files, progress, the protocol's own bookkeeping)
Before the repeats, one --quick run (not timed) compiles whatever numba's cache lacks (after a
change of the kernels the first run would count their compiling, 20-30 s). Repeats: medians over
them (each a whole seed, run one after another in this process), each repeat's parts printed too.
The host is shared: CPU time (process_time) is what is compared.
"""

from __future__ import annotations

import argparse
import functools
import inspect
import shutil
import statistics
import time
from collections import defaultdict
from pathlib import Path

PARTS = ("training", "evaluations", "held-out", "validation", "logging", "figures", "report", "other")


class PartClock:
    """Exclusive CPU time per part: a wrapped call's time goes to its part, minus the time of the
    wrapped calls inside it (which goes to theirs)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._stack: list[list] = []  # [part, start, time of wrapped calls inside]

    def wrap(self, owner, name: str, part: str) -> None:
        fn = getattr(owner, name)
        clock = self

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            entry = [part, time.process_time(), 0.0]
            clock._stack.append(entry)
            try:
                return fn(*args, **kwargs)
            finally:
                clock._stack.pop()
                spent = time.process_time() - entry[1]
                clock.seconds[part] += spent - entry[2]
                if clock._stack:
                    clock._stack[-1][2] += spent

        setattr(owner, name, timed)


def instrument(clock: PartClock) -> None:
    import matplotlib.figure
    import matplotlib.pyplot as plt

    from f16rl.experiments.paper import efficiency, protocol, validate
    from f16rl.learning import learner as L
    from f16rl.recording import recorder as R
    from f16rl.replay import training_log as TL

    clock.wrap(L.Learner, "run_batch", "training")
    clock.wrap(L.Learner, "evaluate", "evaluations")
    clock.wrap(L._GreedyPolicy, "update", "evaluations")
    clock.wrap(L, "_schedule_stats", "evaluations")
    for name in ("on_evaluation", "finish"):
        clock.wrap(efficiency.HeldoutTracker, name, "held-out")
    clock.wrap(validate, "validate", "validation")
    for cls in (TL.TrainingLog, R.Recorder, R._McapWriter):
        for name, v in list(vars(cls).items()):
            if inspect.isfunction(v) and not name.startswith("__"):
                clock.wrap(cls, name, "logging")
    clock.wrap(matplotlib.figure.Figure, "savefig", "figures")
    clock.wrap(plt, "subplots", "figures")
    clock.wrap(plt, "figure", "figures")
    clock.wrap(protocol, "write_report", "report")


def one_seed(a, clock: PartClock, out: Path, quick: bool) -> dict:
    from f16rl.experiments.paper import protocol as paper

    shutil.rmtree(out, ignore_errors=True)
    run = paper.prepare_run(out, seed=a.seed, settings=paper.load_settings(quick=quick), no_jsbsim=a.no_jsbsim)
    clock.seconds.clear()
    c0, t0 = time.process_time(), time.perf_counter()
    paper.execute(run, progress=False, record=not a.no_record)
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    parts = dict(clock.seconds)
    parts["other"] = cpu - sum(parts.values())
    samples = sum(st.samples for st in run.stages.values())
    steps = sum(st.steps for st in run.stages.values())
    return {"cpu": cpu, "wall": wall, "parts": parts, "samples": samples, "steps": steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-record", action="store_true")
    ap.add_argument("--no-jsbsim", action="store_true", help="validate on the linear plant only")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-warmup", action="store_true", help="no --quick run before the repeats")
    ap.add_argument("--out", default="/tmp/bench_paper")
    a = ap.parse_args()
    clock = PartClock()
    instrument(clock)
    if not a.no_warmup:
        r = one_seed(a, clock, Path(a.out), quick=True)
        print(f"warm-up (--quick, not counted): {r['cpu']:.1f} s CPU", flush=True)
    runs = []
    for i in range(a.repeats):
        r = one_seed(a, clock, Path(a.out), a.quick)
        runs.append(r)
        shares = ", ".join(f"{p} {r['parts'].get(p, 0.0):.1f}" for p in PARTS)
        print(f"repeat {i + 1}: {r['cpu']:.1f} s CPU, {r['wall']:.1f} s wall ({shares})", flush=True)
    med = {k: statistics.median(r[k] for r in runs) for k in ("cpu", "wall")}
    what = "--quick" if a.quick else "the thesis protocol"
    print(f"one seed ({what}, seed {a.seed}): {runs[0]['samples'] / 1e6:.2f} M "
          f"samples, {runs[0]['steps'] / 1e6:.2f} M plant steps; median of {a.repeats}: {med['cpu']:.1f} s CPU, "
          f"{med['wall']:.1f} s wall")
    for part in PARTS:
        v = statistics.median(r["parts"].get(part, 0.0) for r in runs)
        print(f"  {part:12s} {v:7.1f} s CPU  {100 * v / med['cpu']:5.1f} %")


if __name__ == "__main__":
    main()
