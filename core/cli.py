"""``python -m core <command>``: one sub-command per pipeline job.

Each command module registers its own parser (``add_parser``) and turns the parsed
arguments into typed calls; nothing below the command layer sees an argparse namespace.
"""

from __future__ import annotations

import argparse
import sys

from core.errors import NiftyError


# Sub-command modules, in the order --help lists them (the pipeline's order).
COMMAND_MODULES = ("mocap", "prior", "data", "data_report", "train", "sample", "eval", "metrics", "demo")


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = argparse.ArgumentParser(prog="python -m core", description="NIFTY for Blender: the core pipeline.")
    sub = parser.add_subparsers(dest="command", metavar="command")
    for name in COMMAND_MODULES:
        module_name = "core.commands.metrics" if name == "metrics" else f"core.commands.{name}"
        if importlib.util.find_spec(module_name) is None:
            continue  # a stage that has not landed in this build
        module = importlib.import_module(module_name)
        (getattr(module, "add_parser", None) or module.add_subparser)(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "handler", None):
        parser.print_help()
        return 2
    try:
        return int(args.handler(args) or 0)
    except NiftyError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
