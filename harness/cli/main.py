"""The ``harness`` command line: one sub-command module per concern, registered here.

Each sub-command module exposes ``register(subparsers)`` which adds its parser and
sets ``func`` (called with the parsed args, returning an exit code).
Errors the user can fix (``UserError`` and its kin) end with a message, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from ..errors import UserError

#: Modules that contribute sub-commands, in the order shown by --help.
COMMAND_MODULES = (
    "harness.cli.dem",
    "harness.cli.dataset",
    "harness.cli.infer",
    "harness.cli.scenarios",
    "harness.cli.measured",
    "harness.cli.bench",
    "harness.cli.figures",
    "harness.cli.regenerate",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="harness",
        description="Ground-truth benchmark harness for granular force inference "
        "(Lee & Hurley, PRE 105, 064902, 2022).",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"harness {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into e.g. `head`, which stopped reading
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
