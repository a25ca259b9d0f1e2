"""``f16rl replay``: play a logged episode again on its plant and check it bit for bit."""

from __future__ import annotations

import argparse

from f16rl.errors import ConfigError


def add_parser(sub) -> None:
    p = sub.add_parser("replay", help="re-drive a logged episode and verify it is bitwise identical",
                       description="Re-drive the plant of a logged episode from its initial state with the "
                                   "logged actions, and check states, series and return bit for bit; in a "
                                   "hierarchical training episode also every layer's logged decisions (the "
                                   "frozen layers' policies re-run along the replayed flight, the learning "
                                   "layer's option holds; a learning-layer action changed into another one "
                                   "that the frozen layers map to the same commands leaves no trace and "
                                   "cannot be verified). A difference exits with status 2.")
    p.add_argument("log", help="run.mcap, or its logs/<run-id>/ folder")
    p.add_argument("--episode", type=int, required=True, metavar="N", help="episode index in the run (from 0)")
    p.add_argument("--plot", metavar="FILE.png", help="draw reference/response, error and action per layer into "
                                                       "FILE (.png, .pdf or .svg; folders created)")
    p.add_argument("--csv", metavar="FILE", help="export the replayed series as CSV (folders created)")
    p.add_argument("--check-policy", action="store_true",
                   help="also re-run the logged greedy policy and check it makes the same decisions")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    import time

    from f16rl.experiments.pendulum.log import is_pendulum_log

    if is_pendulum_log(args.log):
        return _run_pendulum(args)
    from f16rl.recording.reader import open_log
    from f16rl.replay.episode import check_policy, replay_episode

    if args.plot:  # a bad name fails before any work
        from f16rl.recording.plot import check_plot_path

        check_plot_path(args.plot)
    _check_outputs(args)
    log = open_log(args.log)
    t0 = time.perf_counter()
    result = replay_episode(log, args.episode)
    dt_ms = (time.perf_counter() - t0) * 1e3
    result.raise_on_mismatch()
    info = result.info
    checked = ", ".join(k for k in result.checks if not k.startswith("series.")) or "-"
    n_series = sum(k.startswith("series.") and k != "series.sha256" for k in result.checks)
    if "series.sha256" in result.checks:
        checked += ", series digest"
    print(f"episode {result.episode} ({info.get('kind')}, stage {info.get('stage')}, plant {result.context.plant}, "
          f"{result.u.shape[0]} steps): bitwise identical [{checked}"
          f"{f', {n_series} series columns' if n_series else ''}] in {dt_ms:.1f} ms")
    for note in result.notes:
        print(f"note: {note}")
    if args.check_policy:
        n = check_policy(log, result)
        print(f"greedy policy re-run: same decisions at all {n} steps")
    if args.csv:
        from f16rl.recording.export import write_csv

        write_csv(result.series, args.csv)
        print(f"wrote {args.csv}")
    if args.plot:
        from f16rl.recording.plot import plot_episode

        plot_episode(result, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _run_pendulum(args: argparse.Namespace) -> int:
    """A log of ``f16rl pendulum``: re-fly the episode on the compiled dynamics and on Pendulum-v1."""
    import time

    from f16rl.errors import ConfigError
    from f16rl.experiments.pendulum.log import replay_episode

    if args.plot:
        raise ConfigError("--plot draws F-16 episodes; a pendulum log's figures are in its report")
    t0 = time.perf_counter()
    r = replay_episode(args.log, args.episode)
    dt_ms = (time.perf_counter() - t0) * 1e3
    what = f"{r.method}" + (f" {r.torques} torques" if r.method != "pd" else "")
    print(f"episode {r.episode} ({r.kind}, {what}, run {r.run}, Pendulum-v1 seed {r.seed}, 200 steps): bitwise "
          f"identical [total reward {r.total!r}] in {dt_ms:.1f} ms; Pendulum-v1 itself within "
          f"{r.max_gym_difference:.1g}")
    if r.policy_checked:
        print("greedy policy re-flown: same option at every step")
    if args.csv:
        import numpy as np

        from f16rl.fileio import write_text_atomic

        # repr of Python floats: the shortest text that reads back to the same double
        rows = ["step,theta_rad,thdot_rads,torque_nm"] + [
            f"{t},{float(r.theta[t])!r},{float(r.thdot[t])!r},{float(r.torque[t]) if t < r.torque.size else np.nan!r}"
            for t in range(r.theta.size)]
        write_text_atomic(args.csv, "\n".join(rows) + "\n")
        print(f"wrote {args.csv}")
    return 0


def _check_outputs(args: argparse.Namespace) -> None:
    """--csv and --plot must be paths a file may go to (no device node, FIFO or folder): one
    line, exit 2, before the replay runs."""
    from f16rl.fileio import NotARegularFile, check_target

    for flag, value in (("--csv", getattr(args, "csv", None)), ("--plot", getattr(args, "plot", None))):
        if value:
            try:
                check_target(value)
            except NotARegularFile as exc:
                raise ConfigError(f"{flag} {exc}") from None
