"""``f16rl trim``: trim and linearise an aircraft (JSBSim's F-16 or the thesis's Stevens & Lewis
F-16), write trim/<name>.json, print Tables 1-2 beside the thesis's."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path

from f16rl.cli.output import add_json_flag, emit_json
from f16rl.errors import ConfigError

#: --name: a plain file name (letters, digits, . _ -), no leading dot, at most 100 characters
NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]{0,99}")
#: the condition fields of a trim file, as TrimCondition names them
_CONDITION = ("altitude_ft", "speed_fps", "cg_shift_in", "mass_change_lb", "elevator_effectiveness")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "trim",
        help="trim straight and level flight, linearise, write trim/<name>.json",
        description=(
            "Trim an aircraft in straight and level flight (--aircraft: JSBSim's F-16 with direct "
            "elevator and fixed flaps, or stevens-lewis, the thesis's own low-fidelity F-16), "
            "linearise it into the paper's 9-state model and write trim/<name>.json with the trim "
            "state (Table 1 layout), the linear model and the eigenmodes (Table 2 layout). Prints "
            "Tables 1 and 2 beside the thesis's and says, quantity by quantity, whether the trim "
            "reproduces them (alpha, thrust, elevator within 1 % or 0.05 deg, eigenvalues within 2 %)."
        ),
    )
    from f16rl.plants.registry import AIRCRAFT, JSBSIM

    p.add_argument("--aircraft", choices=AIRCRAFT, default=JSBSIM,
                   help="the aircraft: " + ", ".join(AIRCRAFT) + f" (default {JSBSIM})")
    p.add_argument("--altitude-ft", type=float, default=15000.0, help="altitude above sea level, ft (default 15000)")
    p.add_argument("--speed-fps", type=float, default=500.0, help="true airspeed, ft/s (default 500)")
    p.add_argument("--cg-shift-in", type=float, default=0.0, help="CG shift along body x, in, positive aft (default 0)")
    p.add_argument("--mass-change-lb", type=float, default=0.0, help="mass added (+) or removed (-), lb (default 0)")
    p.add_argument("--name", default=None, help="file name without .json: letters, digits, . _ -, no leading dot, "
                                                "at most 100 characters (default f16_h<alt>ft_v<speed>fps[...])")
    p.add_argument("--out-dir", type=Path, default=None,
                   help="output folder, created if missing (default: trim/ under the current working directory)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing trim file made at another condition (default: refuse)")
    add_json_flag(p, "the trim file's content (Tables 1-2, the linear model) and its path")
    p.set_defaults(func=run)


def format_table1(rows: list[dict], thesis: dict | None = None) -> str:
    """Table 1's rows; with ``thesis`` (variable -> SI value) the thesis's SI value beside ours."""
    head = f"{'Variable':<10} {'Value':>12} {'Unit':<6} {'SI value':>12} {'Unit':<6} "
    head += f"{'thesis SI':>10} Description" if thesis else "Description"
    lines = [head, "-" * len(head)]
    for r in rows:
        line = f"{r['variable']:<10} {r['value']:12.4f} {r['unit']:<6} {r['si_value']:12.4f} {r['si_unit']:<6} "
        if thesis:
            line += f"{thesis[r['variable']]:10.2f} "
        lines.append(line + r["description"])
    return "\n".join(lines)


def check_overwrite(path: Path, cond, aircraft: str = "jsbsim") -> None:
    """Refuse to replace ``path`` unless it is a trim file made at ``cond`` of ``aircraft``
    (regenerating one gives the same bytes); e.g. the committed default must not become another
    condition or another aircraft's trim."""
    if not path.exists() and not path.is_symlink():
        return
    from f16rl.aircraft.trim import TrimCondition, describe

    advice = "give another --name, or --force to overwrite it"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        held = TrimCondition(**{k: float(data["condition"][k]) for k in _CONDITION})
    except (OSError, ValueError, KeyError, TypeError):
        raise ConfigError(f"{path} exists and is not an f16rl trim file; {advice}") from None
    if held != cond:
        raise ConfigError(f"{path} holds the trim at {describe(held)}, not {describe(cond)}; {advice}")
    meta = data.get("meta") if isinstance(data.get("meta"), dict) else {}
    held_aircraft = meta.get("aircraft", "jsbsim")
    if held_aircraft != aircraft:
        raise ConfigError(f"{path} holds a trim of the {held_aircraft} aircraft, not {aircraft}; {advice}")


def run(args: argparse.Namespace) -> int:
    for flag, value in (("--altitude-ft", args.altitude_ft), ("--speed-fps", args.speed_fps),
                        ("--cg-shift-in", args.cg_shift_in), ("--mass-change-lb", args.mass_change_lb)):
        if not math.isfinite(value):
            raise ConfigError(f"{flag} must be a finite number (got {value})")
    # the F-16's envelope with a margin (about Mach 2 at altitude, 50 000 ft ceiling): outside it
    # neither aircraft model has data, and a speed near 0 divides by the dynamic pressure
    if not 100.0 <= args.speed_fps <= 2500.0:
        raise ConfigError(f"--speed-fps must be within [100, 2500] ft/s (got {args.speed_fps:g})")
    if not -1000.0 <= args.altitude_ft <= 60000.0:
        raise ConfigError(f"--altitude-ft must be within [-1000, 60000] ft (got {args.altitude_ft:g})")
    if not abs(args.cg_shift_in) <= 20.0:
        raise ConfigError(f"--cg-shift-in must be within +/-20 in (got {args.cg_shift_in:g})")
    if not -5000.0 <= args.mass_change_lb <= 10000.0:
        raise ConfigError(f"--mass-change-lb must be within [-5000, 10000] lb (got {args.mass_change_lb:g})")
    if args.name is not None and not NAME.fullmatch(args.name):
        raise ConfigError(f"--name must be a plain file name of letters, digits, '.', '_' or '-', not starting "
                          f"with a dot, at most 100 characters (got {args.name!r})")

    from f16rl.aircraft.modes import PAPER_TABLE1_SI, format_table2, format_thesis_checks, thesis_checks
    from f16rl.aircraft.trim import TrimCondition
    from f16rl.model import trimfile
    from f16rl.plants.registry import STEVENS_LEWIS

    cond = TrimCondition(args.altitude_ft, args.speed_fps, args.cg_shift_in, args.mass_change_lb)
    name = args.name or default_name(cond, args.aircraft)
    out_dir = args.out_dir if args.out_dir is not None else trimfile.DEFAULT_TRIM_OUT_DIR
    target = out_dir / f"{name}.json"
    if not args.force:
        check_overwrite(target, cond, args.aircraft)  # before the trim: a refused name costs nothing
    from f16rl.fileio import check_output_path

    check_output_path(target)  # an --out-dir that is a file or read-only: one line before the trim
    if args.aircraft == STEVENS_LEWIS:
        from f16rl.plants import Dynamics
        from f16rl.plants import stevens_lewis as SL

        trimmed = SL.trim(cond.altitude_ft, cond.speed_fps, Dynamics(cg_shift_in=cond.cg_shift_in,
                                                                    mass_change_lb=cond.mass_change_lb))
        data = SL.trim_data(name, trimmed, SL.linearise(trimmed))
        provenance = f"{SL.__name__}, model {data['aircraft_digest'][:16]}"
    else:
        from f16rl.aircraft.operating import operating_point, trim_data

        op = operating_point(cond)  # TrimError (exit 2, no file) if untrimmable
        data = trim_data(op, name)
        provenance = f"jsbsim {data['jsbsim_version']}, aircraft {op.aircraft_digest[:16]}"
    loaded = trimfile.from_dict(data)
    checks = thesis_checks(loaded.point, loaded.modes)
    path = trimfile.write_trim(target, data)
    if args.json:
        emit_json(args, {**data, "thesis_checks": checks, "written": str(path)})
        return 0

    p = loaded.point
    print(f"Trim: {name}  ({args.aircraft}: {provenance})")
    print()
    print("Table 1  Longitudinal aircraft trim state (ours | the thesis's SI value)")
    print(format_table1(data["trim_state"], PAPER_TABLE1_SI))
    throttle = "" if math.isnan(p.throttle_cmd_norm) else f"throttle-cmd-norm {p.throttle_cmd_norm:.4f}, "
    print(
        f"elevator {p.elevator_deg:.4f} deg, {throttle}thrust {p.thrust_lbf:.2f} lbf, "
        f"Mach {p.mach:.4f}, qbar {p.qbar_psf:.2f} psf, weight {p.weight_lbs:.1f} lb, CG x {p.cg_x_in:.2f} in"
    )
    print()
    print("Table 2  Eigenmodes of the longitudinal model (ours | thesis)")
    print(format_table2(loaded.modes))
    print()
    print("Against the thesis's Tables 1-2 (the thesis flew Stevens & Lewis' F-16 at 15000 ft, 500 ft/s)")
    print(format_thesis_checks(checks))
    print()
    print(f"wrote {path}")
    return 0


def default_name(cond, aircraft: str) -> str:
    """f16_h<alt>ft_v<speed>fps[...] for JSBSim's F-16 (the committed default's name), the same
    with stevens_lewis_ for the thesis's aircraft."""
    from f16rl.aircraft.operating import trim_name
    from f16rl.plants.registry import STEVENS_LEWIS

    name = trim_name(cond)
    return "stevens_lewis_" + name[len("f16_"):] if aircraft == STEVENS_LEWIS else name
