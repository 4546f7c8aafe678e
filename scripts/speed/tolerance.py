"""What a solver setting (cg_rtol, h_tol, cg_initial_guess) costs and changes on a whole run, beside the time error.

python scripts/speed/tolerance.py REFERENCE.nc DT_CHECK.nc VALUE [VALUE ...] [--key cg_rtol|h_tol|cg_initial_guess]
    [--out DIR]
python scripts/speed/tolerance.py --tumour N VALUE [VALUE ...] [--key ...] [--out DIR]

REFERENCE.nc is a finished run (e.g. the 1000 x 1000 reference of
experiments/wp-resolved-tumour.toml, solved at cg_rtol 1e-8); DT_CHECK.nc the
same run at twice its dt (that study's dt check), whose change measures the
time error. ``--tumour N`` makes both instead: the tumour scene on N x N (mu =
10, M = 1, noise off, t = 30, dt = 0.002 and 0.004) with today's defaults. Each
VALUE reruns REFERENCE's configuration with that ``--key`` (default cg_rtol,
which also starts CG from today's default guess; h_tol: the bound on the
omitted part of H, which sets the support's radius; cg_initial_guess: a name,
e.g. extrapolated three-step), prints its CG iterations,
support and CPU time, and its change from REFERENCE in f (RMS, max) and in the
cells (RMS) at t = 10 (or earlier, if the run ends before) and at the last
time, beside the time error. Runs go to DIR (default: a temporary folder). Set
NUMBA_NUM_THREADS=1 for the serial solve.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from angio_sweep.analysis.errors import run_errors
from angio_sweep.bench.fine import fine_config
from angio_sweep.config.schema import RunConfig
from angio_sweep.config.steppers import SemiImplicitStepper
from angio_sweep.simulation.simulate import run
from angio_sweep.sweep import runfile


def _rows(label: str, ds, reference, times) -> None:
    errors = run_errors(ds, reference, times)
    for k, t in enumerate(times):
        print(
            f"    t = {t:g}: {label:<30} f RMS {errors['field_l2'][k]:.1e}  f max {errors['field_max'][k]:.1e}  "
            f"cells RMS {errors['cells_rms'][k]:.1e}"
        )


def _timed_run(config: RunConfig, path: Path):
    cpu0 = time.process_time()
    ds = run(config)
    cpu = time.process_time() - cpu0
    runfile.write_run(ds, path)
    return ds, cpu


def _describe(label: str, ds, cpu: float) -> None:
    info = json.loads(ds.attrs["solver_info"])
    print(
        f"{label}: CG {info['cg_iterations_mean']:.1f} its/step (max {info['cg_iterations_max']}), H > 0 on "
        f"{float(ds.n_support.mean()):.0f} points (mean of the snapshots), CPU {cpu:.0f} s, "
        f"wall {float(ds.attrs['wall_time']):.0f} s",
        flush=True,
    )


def _made_pair(n: int, out: Path):
    """The tumour scene on n x n at dt = 0.002 (the reference) and 0.004 (its dt check)."""
    pair = []
    for dt in (0.002, 0.004):
        ds, cpu = _timed_run(fine_config(n, 30.0, dt), out / f"tumour-{n}-dt{dt:g}.nc")
        _describe(f"tumour {n} x {n}, dt {dt:g}, defaults", ds, cpu)
        pair.append(ds)
    return pair


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", help="REFERENCE.nc DT_CHECK.nc (unless --tumour), then the values")
    parser.add_argument("--tumour", type=int, metavar="N", help="make the reference and dt check on N x N")
    parser.add_argument("--key", choices=("cg_rtol", "h_tol", "cg_initial_guess"), default="cg_rtol")
    parser.add_argument("--out", type=Path, help="where the runs go (default: a temporary folder)")
    args = parser.parse_intermixed_args()
    n_files = 0 if args.tumour else 2
    if len(args.files) <= n_files:
        parser.error("expected " + ("REFERENCE.nc DT_CHECK.nc and " if n_files else "") + "at least one value")
    values = [v if args.key == "cg_initial_guess" else float(v) for v in args.files[n_files:]]
    out = args.out or Path(tempfile.mkdtemp(prefix="tolerance-"))
    if args.tumour:
        reference, check = _made_pair(args.tumour, out)
    else:
        reference, check = (runfile.read_run(Path(p)) for p in args.files[:2])
    last = float(reference.time.values[-1])
    times = sorted({min(10.0, last), last})
    config = json.loads(reference.attrs["config_json"])
    info = json.loads(reference.attrs["solver_info"])
    print(
        f"reference: {config['stepper']['cg_rtol']=:g}, {config['stepper']['h_tol']=:g}, CG "
        f"{info['cg_iterations_mean']:.1f} its/step (max {info['cg_iterations_max']})"
    )
    _rows("time error (2 dt against dt)", check, reference, times)
    for value in values:
        config["stepper"][args.key] = value
        if args.key == "cg_rtol":
            config["stepper"]["cg_initial_guess"] = SemiImplicitStepper().cg_initial_guess
        ds, cpu = _timed_run(RunConfig.model_validate(config), out / f"{args.key}-{value}.nc")
        _describe(f"{args.key} {value}", ds, cpu)
        _rows("change from the reference", ds, reference, times)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
