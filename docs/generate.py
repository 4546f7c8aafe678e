"""Write the measurements and outputs that the documentation includes, into docs/generated/.

    python docs/generate.py            # every target
    python docs/generate.py suggest    # some of them

Each target runs what a page shows and writes its output (text or JSON) to
``docs/generated/``; the pages include those files (``literalinclude``), so a
figure or number on a page is the output of the command written beside it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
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


def total_error(out: Path = GENERATED) -> Path:
    """The total-error table of each shipped study (``analysis.workprecision.total_error_text``), in Markdown."""
    from angio_sweep.analysis.workprecision import total_error_text
    from angio_sweep.analysis.workprecision.shipped import provenance_text, read_shipped, shipped_tables

    parts = []
    for path in shipped_tables():
        table = read_shipped(path)
        parts += [f"### {table.attrs['description']}", "", f"From {provenance_text(table)}.", ""]
        parts += [total_error_text(table, ["field_l2", "field_max", "cells_rms", "vessel_area"])]
    path = out / "total-error.md"
    path.write_text("\n".join(parts))
    return path


# --- timings: a command run as a user runs it, with its wall-clock and CPU time -------------------


def _timed(args: list[str], cwd: Path, env: dict | None = None) -> dict:
    """Run ``angio-sweep ARGS``; its wall-clock time and the CPU time of it and every process it waited for."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([*CLI, *args], cwd=cwd, env={**os.environ, **(env or {})}, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"angio-sweep {' '.join(args)} exited {done.returncode}: {done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2)}


def _run_files(folder: Path) -> list[dict]:
    import xarray as xr

    out = []
    for path in sorted(folder.glob("*.nc")):
        with xr.open_dataset(path) as ds:
            out.append({k: float(ds.attrs.get(k, math.nan)) for k in RUN_TIMES})
    return out


RUN_TIMES = ("wall_time", "compile_time", "compute_time", "compute_cpu_time")


def _provenance() -> dict:
    import angio_sweep

    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    return {
        "angio_sweep_version": angio_sweep.__version__,
        "commit": git("rev-parse", "HEAD") or "unknown",
        "commit_dirty": bool(git("status", "--porcelain", "--untracked-files=no")),
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "cores": os.cpu_count(),
    }


def _write_timing(name: str, data: dict, lines: list[str], out: Path) -> Path:
    (out / f"{name}.json").write_text(json.dumps(data, indent=1) + "\n")
    path = out / f"{name}.md"
    p = data["provenance"]
    lines += [
        "",
        f"(angio-sweep {p['angio_sweep_version']}, commit {p['commit'][:12]}, {p['date']}, {p['cores']} cores)",
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


QUICK_START = "angio-sweep run experiments/quick.toml"
WP_QUICK = "angio-sweep run experiments/wp-quick.toml"


def quick_start(out: Path = GENERATED) -> Path:
    """The quick start, ``angio-sweep run experiments/quick.toml``: once with numba's cache empty (a fresh
    install compiles every kernel), once again with it filled."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = {"NUMBA_CACHE_DIR": str(tmp / "numba-cache")}  # empty: a fresh install's first run
        for label in ("first run (numba compiles)", "second run (compiled kernels cached)"):
            folder = tmp / label.split()[0]
            timing = _timed(
                ["run", str(ROOT / "experiments" / "quick.toml"), "--out", str(folder), "--quiet"], tmp, env
            )
            rows.append({"label": label, "command": QUICK_START, **timing, "runs": _run_files(folder)})
    data = {"provenance": _provenance(), "rows": rows}
    return _write_timing("quick-start", data, quick_start_lines(data), out)


def quick_start_lines(data: dict) -> list[str]:
    """The quick start's table, from its JSON: CPU times (wall-clock time is about the same on idle cores,
    more when other processes share them)."""
    lines = [
        "| `angio-sweep run experiments/quick.toml` | CPU time of the command | of which the run's stepping |",
        "|---|---|---|",
    ]
    for row in data["rows"]:
        run = row["runs"][0]
        lines.append(f"| {row['label']} | {row['cpu_s']:.1f} s | {run['compute_cpu_time']:.2f} s |")
    return lines


def wp_quick(out: Path = GENERATED) -> Path:
    """The smoke work-precision study, ``angio-sweep run experiments/wp-quick.toml`` (numba's cache as it is)."""
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "wp-quick"
        timing = _timed(["run", str(ROOT / "experiments" / "wp-quick.toml"), "--out", str(folder), "--quiet"], ROOT)
        runs = _run_files(folder)
        backend = _backend_start(folder)
    data = {"provenance": _provenance(), "command": WP_QUICK, **timing, "runs": len(runs), "backend_start_s": backend}
    data["sum_compute_s"] = round(sum(r["compute_time"] for r in runs), 2)
    data["sum_wall_s"] = round(sum(r["wall_time"] for r in runs), 2)
    data["sum_compute_cpu_s"] = round(sum(r["compute_cpu_time"] for r in runs), 2)
    return _write_timing("wp-quick", data, wp_quick_lines(data), out)


def wp_quick_lines(data: dict) -> list[str]:
    """The smoke study's table, from its JSON."""
    return [
        "| `angio-sweep run experiments/wp-quick.toml` | |",
        "|---|---|",
        f"| runs | {data['runs']} |",
        f"| CPU time of the command and its dask workers | {data['cpu_s']:.0f} s |",
        f"| the runs' stepping, summed (CPU) | {data['sum_compute_cpu_s']:.0f} s |",
    ]


def _backend_start(folder: Path) -> float:
    """Seconds from the sweep's start to its backend being ready (runlog.jsonl)."""
    from datetime import datetime

    events = [json.loads(line) for line in (folder / "runlog.jsonl").read_text().splitlines() if line.strip()]
    at = {
        e["event"]: datetime.fromisoformat(e["time"]) for e in events if e["event"] in ("sweep-start", "backend-ready")
    }
    return round((at["backend-ready"] - at["sweep-start"]).total_seconds(), 1) if len(at) == 2 else math.nan


TARGETS = {"suggest": suggest, "total-error": total_error, "quick-start": quick_start, "wp-quick": wp_quick}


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
