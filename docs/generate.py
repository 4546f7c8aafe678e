"""Write the measurements and outputs that the documentation includes, into docs/generated/.

    python docs/generate.py            # every target
    python docs/generate.py suggest    # some of them

Each target runs what a page shows and writes its output (text or JSON) to
``docs/generated/``; the pages include those files (``literalinclude``), so a
figure or number on a page is the output of the command written beside it.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
GENERATED = DOCS / "generated"
CLI = [sys.executable, "-m", "angio_sweep.cli.main"]


def _cli(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "100"}
    return subprocess.run([*CLI, *args], cwd=cwd, env=env, capture_output=True, text=True, check=False)


def suggest(out: Path = GENERATED) -> Path:
    """``angio-sweep suggest tumour --tol 1e-2`` in an empty folder (a fresh clone: the shipped tables answer)."""
    args = ["suggest", "tumour", "--tol", "1e-2"]
    with tempfile.TemporaryDirectory() as empty:
        done = _cli(args, Path(empty))
    if done.returncode not in (0, 1):
        raise SystemExit(f"angio-sweep {' '.join(args)} exited {done.returncode}: {done.stderr}")
    path = out / "suggest-tumour.txt"
    path.write_text(f"$ angio-sweep {' '.join(args)}\n{done.stdout}")
    return path


TARGETS = {"suggest": suggest}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("targets", nargs="*", choices=[[], *TARGETS], help="what to write (default: everything)")
    args = parser.parse_args(argv)
    GENERATED.mkdir(exist_ok=True)
    for name in args.targets or TARGETS:
        print(f"wrote {TARGETS[name]().relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
