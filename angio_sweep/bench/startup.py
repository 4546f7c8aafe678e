"""Start-up time of the command line: ``angio-sweep bench-startup``.

Each command runs in a fresh interpreter (a subprocess, so nothing is imported beforehand), N times; the
best of the N is printed (the least disturbed by other processes), with the median. The default commands
are those a user types first: ``--help``, ``--version``, ``params`` and ``validate`` of a shipped
experiment file; the interpreter alone (``python -c pass``) is the baseline in the same run, and each
command's time above it is what the package costs. Imports inside functions (``angio_sweep/``) exist for
this figure: each says why where it stands.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
DEFAULT_COMMANDS = (["--help"], ["--version"], ["params"], ["validate", str(EXPERIMENTS / "tumour.toml")])
# the interpreter and the console script's own entry point, without a shell or the script wrapper
ENTRY = "import sys; from angio_sweep.cli.main import main; sys.argv[0] = 'angio-sweep'; sys.exit(main())"


def time_command(argv: list[str], repeat: int, python: str = sys.executable) -> list[float]:
    """Wall seconds of ``repeat`` fresh runs of ``angio-sweep ARGV`` (``argv`` None: ``python -c pass``)."""
    cmd = [python, "-c", "pass"] if argv is None else [python, "-c", ENTRY, *argv]
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        done = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        times.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise RuntimeError(f"angio-sweep {' '.join(argv or [])} exited {done.returncode}: {done.stderr[-500:]}")
    return times


def startup_times(commands, repeat: int, python: str = sys.executable) -> list[tuple[str, float, float]]:
    """(label, best, median) for the interpreter alone, then each command."""
    rows = []
    for argv in [None, *commands]:
        times = time_command(argv, repeat, python)
        label = "python -c pass" if argv is None else "angio-sweep " + " ".join(argv)
        rows.append((label, min(times), statistics.median(times)))
    return rows


def report(rows, repeat: int) -> str:
    base = rows[0][1]
    lines = [f"start-up, best of {repeat} fresh processes (median beside it); above: minus the interpreter's"]
    for label, best, median in rows:
        above = "" if label == rows[0][0] else f"  (+{best - base:.3f} s)"
        lines.append(f"  {best:6.3f} s  median {median:6.3f} s  {label}{above}")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=5, metavar="N", help="fresh runs of each command (default 5)")
    parser.add_argument(
        "--command",
        action="append",
        metavar="ARGS",
        help="a command line to time instead of the defaults, e.g. --command 'show results/quick' or --command=--help (repeatable)",
    )
    parser.add_argument("--python", default=sys.executable, help="the interpreter to run (default: this one)")


def command(args: argparse.Namespace) -> int:
    if args.repeat < 1:
        print(f"error: --repeat must be at least 1, got {args.repeat}", file=sys.stderr)
        return 2
    commands = [c.split() for c in args.command] if args.command else list(DEFAULT_COMMANDS)
    try:
        rows = startup_times(commands, args.repeat, args.python)
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(report(rows, args.repeat))
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.startup", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return command(parser.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
