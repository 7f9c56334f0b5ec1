"""``cograsp twin``: the twin's command group, registered as the entry point ``twin = "cograsp.sim_twin.cli:register"``.

Its subcommands live in their own modules, each with ``register(twin_subparsers)`` that adds one subparser whose
``func`` runs it; add a module to ``SUBCOMMANDS`` to add one (``twin serve``: the twin on the bus in place of the
robots). Heavy imports (pybullet, the planner) happen inside ``func``.
"""

from __future__ import annotations

import argparse
import importlib

SUBCOMMANDS = ("cograsp.sim_twin.replay_cmd", "cograsp.sim_twin.serve_cmd")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("twin", help="the PyBullet twin: replay validation of planned pairs; the robots' stand-in",
                       description="The PyBullet simulation twin built from the same configs as the planner.")
    twin_sub = p.add_subparsers(dest="twin_command", metavar="TWIN_COMMAND")
    twin_sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(name).register(twin_sub)
