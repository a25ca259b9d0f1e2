"""``f16rl compare``: the linear model against the JSBSim F-16, open loop from trim."""

from __future__ import annotations

import argparse
import json
import sys

from f16rl.errors import ConfigError

DEFAULT_PLOT = "logs/compare-{signal}.png"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare",
        help="drive the linear and the JSBSim plant from trim with the same inputs and compare",
        description=(
            "Drive the linear plant and the nonlinear JSBSim plant from the trim with the same "
            "open-loop input; print each state's max and RMS error, absolute and as % of the "
            "JSBSim peak deviation from trim, and plot both time traces."
        ),
    )
    p.add_argument("--signal", choices=("doublet", "3211", "thrust-step"), default="doublet",
                   help="input: elevator doublet, elevator 3211, or thrust step (default doublet)")
    p.add_argument("--amplitude-deg", type=float, default=0.25,
                   help="elevator pulse amplitude, deg (default 0.25)")
    p.add_argument("--amplitude-lbf", type=float, default=500.0,
                   help="thrust step amplitude, lbf (default 500)")
    p.add_argument("--duration-s", type=float, default=10.0, help="run length, s (default 10)")
    p.add_argument("--unit-s", type=float, default=1.0,
                   help="length of one doublet/3211 unit, s (default 1)")
    p.add_argument("--start-s", type=float, default=1.0, help="input start time, s (default 1)")
    p.add_argument("--trim", metavar="PATH", default=None,
                   help="trim file (default: the committed trim/f16_h15000ft_v500fps.json)")
    p.add_argument("--delay-steps", type=int, default=1,
                   help="linear plant's input delay in steps; 1 mimics JSBSim (default 1)")
    p.add_argument("--plot", metavar="PATH", default=None,
                   help=f"PNG of both traces (default {DEFAULT_PLOT})")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG")
    p.add_argument("--json", action="store_true", help="print the errors as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from f16rl.experiments import compare

    if args.delay_steps < 0:
        raise ConfigError(f"--delay-steps must be >= 0 (got {args.delay_steps})")
    result = compare.run_compare(
        args.signal, duration_s=args.duration_s, amplitude_deg=args.amplitude_deg,
        amplitude_lbf=args.amplitude_lbf, unit_s=args.unit_s, start_s=args.start_s,
        trim=args.trim, linear_input_delay_steps=args.delay_steps,
    )
    amplitude = (f"{args.amplitude_lbf:g} lbf" if args.signal == "thrust-step"
                 else f"+/-{args.amplitude_deg:g} deg, {args.unit_s:g} s units")
    title = f"{args.signal} ({amplitude}), {args.duration_s:g} s: linear vs jsbsim"
    plot_path = None
    if not args.no_plot:
        plot_path = str(compare.plot(result, args.plot or DEFAULT_PLOT.format(signal=args.signal), title))
    if args.json:
        doc = compare.to_json(result)
        doc.update(signal=args.signal, amplitude_deg=args.amplitude_deg, amplitude_lbf=args.amplitude_lbf,
                   unit_s=args.unit_s, start_s=args.start_s, linear_input_delay_steps=args.delay_steps,
                   plot=plot_path)
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(title)
        print(compare.format_table(result))
        if plot_path:
            print(f"plot: {plot_path}")
    return 0
