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

#: Modules that contribute sub-commands, in the order shown by --help, and the commands each
#: registers: running one command declares only its module's parsers (declaring all of them
#: imports the workers, the DEM configuration and the sweep's flags: ~0.1 s of a cold
#: `harness infer`); tests/test_cli_details.py checks the names against the parsers.
COMMANDS = {
    "harness.cli.dem": ("dem",),
    "harness.cli.dataset": ("dataset",),
    "harness.cli.infer": ("infer",),
    "harness.cli.scenarios": ("run", "report", "compare"),
    "harness.cli.measured": ("infer-measured", "export-measured", "measured-validate"),
    "harness.cli.bench": ("bench", "methods"),
    "harness.cli.figures": ("force-networks",),
    "harness.cli.regenerate": ("regenerate",),
}
COMMAND_MODULES = tuple(COMMANDS)


def _command_of(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option), if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or only of ``command`` (an unknown name: of every one)."""
    parser = argparse.ArgumentParser(
        prog="harness",
        description="Ground-truth benchmark harness for granular force inference "
        "(Lee & Hurley, PRE 105, 064902, 2022).",
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    only = [m for m, names in COMMANDS.items() if command in names]
    for name in only or COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        build_parser().print_help()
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
