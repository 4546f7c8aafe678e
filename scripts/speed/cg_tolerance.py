"""What the CG tolerance costs and changes on a whole run, beside the time error.

python scripts/speed/cg_tolerance.py REFERENCE.nc DT_CHECK.nc RTOL [RTOL ...] [--out DIR]

REFERENCE.nc is a finished run (e.g. the 1000 x 1000 reference of
experiments/wp-resolved-tumour.toml, solved at cg_rtol 1e-8); DT_CHECK.nc the
same run at twice its dt (that study's dt check), whose change measures the
time error. Each RTOL reruns REFERENCE's configuration with that ``cg_rtol``
and the extrapolated initial guess, prints its CG iterations and CPU time, and
its change from REFERENCE in f (RMS, max) and in the cells (RMS) at t = 10 (or
earlier, if the run ends before) and at the last time, beside the time error.
Runs go to DIR (default: a temporary folder). Set NUMBA_NUM_THREADS=1 for the
serial solve.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from angio_sweep.analysis.errors import run_errors
from angio_sweep.config.schema import RunConfig
from angio_sweep.model.simulate import run
from angio_sweep.sweep import storage


def _rows(label: str, ds, reference, times) -> None:
    errors = run_errors(ds, reference, times)
    for k, t in enumerate(times):
        print(f"    t = {t:g}: {label:<30} f RMS {errors['field_l2'][k]:.1e}  f max {errors['field_max'][k]:.1e}  "
              f"cells RMS {errors['cells_rms'][k]:.1e}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reference", type=Path)
    parser.add_argument("dt_check", type=Path)
    parser.add_argument("rtol", type=float, nargs="+")
    parser.add_argument("--out", type=Path, help="where the runs go (default: a temporary folder)")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="cg-tol-"))
    reference, check = storage.read_run(args.reference), storage.read_run(args.dt_check)
    last = float(reference.time.values[-1])
    times = sorted({min(10.0, last), last})
    config = json.loads(reference.attrs["config_json"])
    info = json.loads(reference.attrs["solver_info"])
    print(f"reference: {args.reference}, cg_rtol {config['stepper']['cg_rtol']:g}, CG "
          f"{info['cg_iterations_mean']:.1f} its/step (max {info['cg_iterations_max']})")
    _rows("time error (2 dt against dt)", check, reference, times)
    for rtol in args.rtol:
        config["stepper"].update(cg_rtol=rtol, cg_initial_guess="extrapolated")
        cpu0 = time.process_time()
        ds = run(RunConfig.model_validate(config))
        cpu = time.process_time() - cpu0
        storage.write_run(ds, out / f"rtol-{rtol:g}.nc")
        info = json.loads(ds.attrs["solver_info"])
        print(f"cg_rtol {rtol:g}, extrapolated: CG {info['cg_iterations_mean']:.1f} its/step (max "
              f"{info['cg_iterations_max']}), CPU {cpu:.0f} s, wall {float(ds.attrs['wall_time']):.0f} s")
        _rows("change from the reference", ds, reference, times)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
