"""JSBSim plant steps/s beside JSBSim's raw run() rate, measured in the same run.

Interleaved repeats (plant block, raw block, ...) and medians, because the host is noisy.
The raw loop calls ``fdm.run()`` on the plant's own FGFDMExec with nothing else. The
elevator doublet (+/-0.1 deg, 2 s period) is built before the timed loops: making the
action is the caller's cost, not the plant's (built inline it took ~1.5 points off the ratio).
Target: the plant keeps >= 80 % of the raw rate.

    /work/venv/bin/python benchmarks/bench_jsbsim_plant.py [--repeats 15] [--steps 4000]
"""

from __future__ import annotations

import argparse
import statistics
import time

from f16rl.plants.jsbsim import JSBSimPlant


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--steps", type=int, default=4000)
    args = ap.parse_args()

    plant = JSBSimPlant()
    fdm = plant.session.fdm
    step = plant.step
    hold = plant.velocity_hold_thrust_lbf
    actions = [(0.0, 0.1 if (k // 200) % 2 else -0.1) for k in range(args.steps)]
    elevator = [a[1] for a in actions]
    plant_rates, raw_rates, hold_rates = [], [], []
    for _ in range(args.repeats):
        plant.reset()
        t = time.perf_counter()
        for a in actions:
            step(a)
        plant_rates.append(args.steps / (time.perf_counter() - t))
        t = time.perf_counter()
        for _k in range(args.steps):
            fdm.run()
        raw_rates.append(args.steps / (time.perf_counter() - t))
        plant.reset()
        t = time.perf_counter()
        for de in elevator:
            step((hold(), de))
        hold_rates.append(args.steps / (time.perf_counter() - t))
    p, r, h = (statistics.median(x) for x in (plant_rates, raw_rates, hold_rates))
    print(f"raw fdm.run():                 {r:10.0f} steps/s")
    print(f"JSBSimPlant.step:              {p:10.0f} steps/s  ({100 * p / r:.1f} % of raw; target >= 80 %)")
    print(f"step + velocity-hold thrust:   {h:10.0f} steps/s  ({100 * h / r:.1f} % of raw)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
