"""The ``angio-sweep`` command: a parser over the commands of ``registry`` and its exit codes.

Exit codes: 0 success, 1 a run failed, 2 invalid input (a one-line ``error: ...``
on stderr, never a traceback). Only the command being run gets its arguments,
and so imports its module: ``--help`` and ``--version`` import none.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .._version import __version__
from ..config.errors import ConfigError
from ..sweep.folder_errors import CorruptRunWarning, FolderFileError
from .common import EXIT_INVALID, InputError
from .registry import COMMANDS

DESCRIPTION = (
    "Simulate a multicellular model of angiogenesis (cells + Cahn-Hilliard fibronectin) from TOML experiment files."
)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``angio-sweep``; with ``command``, the arguments of that command only (else of every one)."""
    parser = argparse.ArgumentParser(prog="angio-sweep", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for entry in COMMANDS.values():
        sub = commands.add_parser(entry.name, help=entry.description, description=entry.description)
        if command is None or entry.name == command:
            entry.add_arguments(sub)
            sub.set_defaults(entry=entry)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The command named on the command line (the first word that is not an option), if it is one."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


def _show_warning(message, category, filename, lineno, file=None, line=None, _default=warnings.showwarning):
    """A damaged file left out is one ``warning:`` line naming it (not Python's source-line format)."""
    if issubclass(category, CorruptRunWarning):
        print(f"warning: {message}", file=sys.stderr if file is None else file)
    else:
        _default(message, category, filename, lineno, file, line)


def main(argv: list[str] | None = None) -> int:
    """Run ``angio-sweep`` with ``argv`` (default: the command line) and return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    warnings.showwarning = _show_warning
    try:
        args = build_parser(_command_of(argv) or "").parse_args(argv)
    except SystemExit as exit_:  # --help, --version, usage errors: argparse has printed its message
        return exit_.code if isinstance(exit_.code, int) else EXIT_INVALID
    try:
        return args.entry.load()(args)
    except (ConfigError, InputError, FolderFileError) as err:  # FolderFileError: a damaged or outside file, named
        print(f"error: {err}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt as err:
        # a sweep says what it leaves (sweep.progress.SweepInterrupted); running the same command resumes it
        text = str(err) or "interrupted"
        if text != "interrupted":
            import shlex  # only on Ctrl-C

            text += f"; to resume, run the same command again: angio-sweep {shlex.join(argv)}"
        print(text, file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into a reader that stopped early, e.g. `| head`
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 141


if __name__ == "__main__":
    sys.exit(main())
