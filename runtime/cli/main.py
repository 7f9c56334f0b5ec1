"""The ``cograsp`` command.

Subcommands of the runtime live in this package; other packages (learning/, export/, sim_twin/) add theirs as
entry points in the group ``cograsp.commands``: ``name = "package.module:register"`` where ``register(subparsers)``
adds one subparser whose ``func`` runs it. Modules registered that way import heavy dependencies (torch) inside
``func`` only, so ``cograsp --help`` stays fast and torch-free.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import entry_points

from cograsp.runtime.drake_log import quiet_drake
from cograsp.runtime.errors import CograspError

ENTRY_POINT_GROUP = "cograsp.commands"


def build_parser() -> argparse.ArgumentParser:
    from cograsp.runtime.cli import bus_cmd, candidates_cmd, plan_cmd, rank_cmd, run_cmd, scene_cmd

    parser = argparse.ArgumentParser(
        prog="cograsp",
        description="Cooperative grasping and collective object transport: scenes, candidates, planning, twin.",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    scene_cmd.register(sub)
    candidates_cmd.register(sub)
    plan_cmd.register(sub)
    bus_cmd.register(sub)
    rank_cmd.register(sub)
    run_cmd.register(sub)
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        ep.load()(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    quiet_drake(args.verbose, import_pydrake=False)
    try:
        return int(args.func(args) or 0)
    except CograspError as exc:
        print(f"cograsp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
