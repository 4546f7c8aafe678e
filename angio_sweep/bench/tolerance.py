"""What a solver setting (cg_rtol, h_tol, cg_initial_guess) costs and changes on a whole run, beside the time error.

    python -m angio_sweep.bench.tolerance REFERENCE.nc DT_CHECK.nc VALUE [VALUE ...] [--key KEY] [--out DIR]
    python -m angio_sweep.bench.tolerance --tumour N VALUE [VALUE ...] [--t-end T] [--key KEY] [--out DIR]

REFERENCE.nc is a finished run (e.g. the 1000 x 1000 reference of experiments/wp-resolved-tumour.toml,
solved at cg_rtol 1e-8); DT_CHECK.nc the same run at twice its dt (that study's dt check), whose change
measures the time error. ``--tumour N`` makes both instead: the tumour scene on N x N (mu = 10, M = 1,
noise off, to ``--t-end``, default 30, at dt = 0.002 and 0.004) with the package's defaults. Each VALUE
reruns REFERENCE's configuration with that ``--key`` (default cg_rtol, which also starts CG from the
default guess; h_tol: the bound on the omitted part of H, which sets the support's radius;
cg_initial_guess: a name, e.g. extrapolated three-step) and prints its CG iterations, support and CPU
time, and its change from REFERENCE in f (RMS, max) and in the cells (RMS) at t = 10 (or earlier, if the
run ends before) and at the last time, beside the time error. Every run goes through the sweep runner
into DIR/reference and DIR/KEY
(default: a temporary folder), where a second call finds it. Set NUMBA_NUM_THREADS=1 for the
serial solve.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import tempfile
from pathlib import Path

from ..analysis.errors import run_errors
from ..api import run_configs
from ..config.schema import RunConfig
from ..config.steppers import SemiImplicitStepper
from ..sweep import runfile
from .fine import fine_config

KEYS = ("cg_rtol", "h_tol", "cg_initial_guess")


def rows(label: str, ds, reference, times) -> list[str]:
    errors = run_errors(ds, reference, times)
    return [
        f"    t = {t:g}: {label:<30} f RMS {errors['field_l2'][k]:.1e}  f max {errors['field_max'][k]:.1e}  "
        f"cells RMS {errors['cells_rms'][k]:.1e}"
        for k, t in enumerate(times)
    ]


def describe(label: str, ds) -> str:
    info = json.loads(ds.attrs["solver_info"])
    return (
        f"{label}: CG {info['cg_iterations_mean']:.1f} its/step (max {info['cg_iterations_max']}), H > 0 on "
        f"{float(ds.n_support.mean()):.0f} points (mean of the snapshots), CPU {float(ds.attrs['compute_cpu_time']):.0f} s, "
        f"wall {float(ds.attrs['wall_time']):.0f} s"
    )


def variants(reference, key: str, values) -> list[RunConfig]:
    """REFERENCE's configuration with ``key`` set to each value (cg_rtol: with the default initial guess)."""
    out = []
    for value in values:
        config = json.loads(reference.attrs["config_json"])
        config["stepper"][key] = value
        if key == "cg_rtol":
            config["stepper"]["cg_initial_guess"] = SemiImplicitStepper().cg_initial_guess
        out.append(RunConfig.model_validate(config))
    return out


def study(reference, check, key: str, values, out: Path, log=print) -> None:
    last = float(reference.time.values[-1])
    times = sorted({min(10.0, last), last})
    config = json.loads(reference.attrs["config_json"])
    info = json.loads(reference.attrs["solver_info"])
    log(
        f"reference: cg_rtol {config['stepper']['cg_rtol']:g}, h_tol {config['stepper']['h_tol']:g}, CG "
        f"{info['cg_iterations_mean']:.1f} its/step (max {info['cg_iterations_max']})"
    )
    for line in rows("time error (2 dt against dt)", check, reference, times):
        log(line)
    runs = run_configs(
        variants(reference, key, values), out / key, name=f"tolerance-{key}", labels=[f"{key} {v}" for v in values]
    )
    for value, ds in zip(values, runs, strict=True):
        log(describe(f"{key} {value}", ds))
        for line in rows("change from the reference", ds, reference, times):
            log(line)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m angio_sweep.bench.tolerance", description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", help="REFERENCE.nc DT_CHECK.nc (unless --tumour), then the values")
    parser.add_argument("--tumour", type=int, metavar="N", help="make the reference and dt check on N x N")
    parser.add_argument("--t-end", type=float, default=30.0, metavar="T", help="with --tumour: end time (default 30)")
    parser.add_argument("--key", choices=KEYS, default="cg_rtol")
    parser.add_argument("--out", type=Path, help="where the runs go (default: a temporary folder, removed)")
    args = parser.parse_intermixed_args(argv)
    n_files = 0 if args.tumour else 2
    if len(args.files) <= n_files:
        parser.error("expected " + ("REFERENCE.nc DT_CHECK.nc and " if n_files else "") + "at least one value")
    try:
        values = [v if args.key == "cg_initial_guess" else float(v) for v in args.files[n_files:]]
    except ValueError as err:
        parser.error(f"--key {args.key}: {err}")
    with contextlib.ExitStack() as stack:
        out = args.out or Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="tolerance-")))
        if args.tumour:
            pair = [fine_config(args.tumour, args.t_end, dt) for dt in (0.002, 0.004)]
            reference, check = run_configs(
                pair, out / "reference", name="tolerance-reference", labels=["dt 0.002", "dt 0.004"]
            )
            for dt, ds in zip((0.002, 0.004), (reference, check), strict=True):
                print(describe(f"tumour {args.tumour} x {args.tumour}, dt {dt:g}, defaults", ds), flush=True)
        else:
            reference, check = (runfile.read_run(Path(p)) for p in args.files[:2])
        study(reference, check, args.key, values, out, log=lambda line: print(line, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
