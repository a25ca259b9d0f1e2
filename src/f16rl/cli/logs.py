"""``f16rl logs``: inspect a run's MCAP log, or salvage the log of a killed run."""

from __future__ import annotations

import argparse

from f16rl.cli.output import add_json_flag, emit_json


def add_parser(sub) -> None:
    p = sub.add_parser("logs", help="inspect or recover an MCAP run log",
                       description="Inspect an f16rl MCAP log (info) or rewrite the log of a killed run "
                                   "into a valid, indexed file (recover).")
    cmds = p.add_subparsers(dest="logs_command", metavar="ACTION")
    cmds.required = True
    info = cmds.add_parser("info", help="runs, stages, episode counts per stage and kind, time span, attachments",
                           description="Runs, status, stages, episode counts per stage and kind, time span, series "
                                       "and attachments of an f16rl MCAP log. An indexed log (closed by its writer, "
                                       "or recovered) is read by its summary section and index, a chunk at a time; "
                                       "a file without them (formats 1.x and 2.x) is read whole, and the output "
                                       "says so.")
    info.add_argument("log", help="run.mcap, or its logs/<run-id>/ folder")
    add_json_flag(info, "the same facts (run, format, status, time span, stages, series, events, attachments)")
    info.set_defaults(func=_info)
    rec = cmds.add_parser("recover",
                          help="salvage every completed episode of a killed or damaged run into a valid file",
                          description="Rewrite the log of a killed run (or one with damaged bytes) into a valid, "
                                      "indexed MCAP file with every complete episode: all before the first "
                                      "damaged record, and the intact ones after it. It says what was lost, from the "
                                      "log's own records: the damaged records skipped, the episodes missing between "
                                      "kept ones, and the tail (the record the file ends in, and the episodes after "
                                      "the last kept one that the surviving records number).")
    rec.add_argument("log", help="the damaged run.mcap, or its logs/<run-id>/ folder")
    rec.add_argument("-o", "--output", help="output file (default: run.recovered.mcap beside run.mcap, "
                                            "i.e. the input's name with .mcap replaced by .recovered.mcap)")
    rec.set_defaults(func=_recover)


def _info(args: argparse.Namespace) -> int:
    from f16rl.experiments.pendulum import log as pendulum_log
    from f16rl.recording import info

    source = pendulum_log if pendulum_log.is_pendulum_log(args.log) else info
    if args.json:
        emit_json(args, source.summary(args.log))
    else:
        print(source.describe(args.log))
    return 0


def _recover(args: argparse.Namespace) -> int:
    from f16rl.experiments.pendulum import log as pendulum_log
    from f16rl.recording.recover import recover

    if pendulum_log.is_pendulum_log(args.log):  # its own record layout (issue 25 item 9)
        print(pendulum_log.recover_log(args.log, args.output))
        return 0
    print(recover(args.log, args.output).describe())
    return 0
