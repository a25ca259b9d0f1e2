"""What the held-out curves (experiments/paper/efficiency.py: every top-layer run flies the held-out
tasks with its best policy so far at 1-2-5 x 10^k plant steps and at its end) cost the protocol:
one paper run with them and one without (the tracker switched off), CPU time, medians of
interleaved repeats, the ratio in one run. Budget (issue 21 item 1): the protocol's time within 10 %.

Run: python benchmarks/bench_heldout_curve.py [--settings quick|FILE.toml] [--repeats 3] [--plants linear]
The default: the quick protocol's settings (the README's main command), validated on the linear
plant only (JSBSim's validation flights cost the same in both arms and would only dilute the ratio).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import statistics
import tempfile
import time
from dataclasses import replace

from f16rl.experiments.paper import protocol as paper


def one_run(settings, seed: int, curves: bool) -> tuple[float, int]:
    """(CPU seconds of one paper run without its log, held-out flights flown)."""
    trackers = []
    real = paper._heldout_tracker

    def kept(*a, **k):
        tracker, plant = real(*a, **k)
        if tracker is not None:
            trackers.append(tracker)
        return tracker, plant

    paper._heldout_tracker = kept if curves else (lambda *a, **k: (None, None))
    try:
        with tempfile.TemporaryDirectory() as d:
            run = paper.prepare_run(d, seed=seed, settings=settings)
            t0 = time.process_time()
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                paper.execute(run, progress=False, record=False)
            return time.process_time() - t0, sum(t.flights for t in trackers)
    finally:
        paper._heldout_tracker = real


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="quick", help="quick (the packaged quick settings) or a settings TOML")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plants", default="linear", help="validation plants, comma-separated (default: linear)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    settings = paper.load_settings(quick=True) if args.settings == "quick" else paper.load_settings_file(args.settings)
    settings = replace(settings, validation_plants=tuple(p for p in args.plants.split(",") if p))
    one_run(replace(settings, max_samples={s: 24_000 for s in settings.strategies}), args.seed, True)  # warm
    on, off, n = [], [], 0
    for _ in range(args.repeats):  # interleaved: the host's load moves both arms alike
        t, n = one_run(settings, args.seed, True)
        on.append(t)
        off.append(one_run(settings, args.seed, False)[0])
    ratios = [a / b for a, b in zip(on, off)]
    print(f"settings {settings.name}, seed {args.seed}, validation on {', '.join(settings.validation_plants) or '-'}, "
          f"{args.repeats} interleaved repeats")
    print(f"with held-out curves    {statistics.median(on):7.2f} s CPU (median; {n} held-out flights per run)")
    print(f"without                 {statistics.median(off):7.2f} s CPU")
    print(f"ratio (median of the per-repeat ratios) {statistics.median(ratios):.3f}  "
          f"[{min(ratios):.3f} .. {max(ratios):.3f}]")


if __name__ == "__main__":
    main()
