"""What the CG tolerance costs and changes on a whole run, beside the time error.

python scripts/speed/cg_tolerance.py REFERENCE.nc DT_CHECK.nc RTOL [RTOL ...] [--out DIR]

REFERENCE.nc is a finished run (e.g. the 1000 x 1000 reference of
experiments/wp-resolved-tumour.toml, solved at cg_rtol 1e-8); DT_CHECK.nc the
same run at twice its dt (that study's dt check), whose change measures the
time error. Each RTOL reruns REFERENCE's configuration with that ``cg_rtol``
and the extrapolated initial guess, prints its CG iterations and CPU time, and
its change from REFERENCE in f (RMS, max) and in the cells (RMS) at t = 10 (or
earlier, if the run ends before) and at the last time, beside the time error. Runs go to DIR (default: a temporary
folder). Set NUMBA_NUM_THREADS=1 for the serial solve.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from angio_sweep.config.schema import RunConfig
from angio_sweep.model.simulate import run
from angio_sweep.sweep import storage


def _change(a, b, t: float) -> tuple[float, float, float]:
    fa, fb = a.f.sel(time=t).values, b.f.sel(time=t).values
    xa = a.position.sel(cell_time=t, method="nearest").values
    xb = b.position.sel(cell_time=t, method="nearest").values
    return (float(np.sqrt(np.mean((fa - fb) ** 2))), float(np.abs(fa - fb).max()),
            float(np.sqrt(np.mean(np.sum((xa - xb) ** 2, axis=-1)))))


def _row(label: str, change: tuple[float, float, float]) -> str:
    return f"    {label:<34} f RMS {change[0]:.1e}  f max {change[1]:.1e}  cells RMS {change[2]:.1e}"


def main(argv: list[str]) -> int:
    out = Path(argv[argv.index("--out") + 1]) if "--out" in argv else Path(tempfile.mkdtemp(prefix="cg-tol-"))
    args = [a for i, a in enumerate(argv) if a != "--out" and (i == 0 or argv[i - 1] != "--out")]
    reference, check = storage.read_run(args[0]), storage.read_run(args[1])
    last = float(reference.time.values[-1])
    times = sorted({min(10.0, last), last})
    config = json.loads(reference.attrs["config_json"])
    info = json.loads(reference.attrs["solver_info"])
    print(f"reference: {args[0]}, cg_rtol {config['stepper']['cg_rtol']:g}, CG {info['cg_iterations_mean']:.1f} "
          f"its/step (max {info['cg_iterations_max']})")
    for t in times:
        print(f"  t = {t:g}")
        print(_row("time error (2 dt against dt)", _change(check, reference, t)))
    for rtol in (float(a) for a in args[2:]):
        config["stepper"].update(cg_rtol=rtol, cg_initial_guess="extrapolated")
        cpu0 = time.process_time()
        ds = run(RunConfig.model_validate(config))
        cpu = time.process_time() - cpu0
        storage.write_run(ds, out / f"rtol-{rtol:g}.nc")
        info = json.loads(ds.attrs["solver_info"])
        print(f"cg_rtol {rtol:g}, extrapolated: CG {info['cg_iterations_mean']:.1f} its/step (max "
              f"{info['cg_iterations_max']}), CPU {cpu:.0f} s, wall {float(ds.attrs['wall_time']):.0f} s")
        for t in times:
            print(_row(f"t = {t:g}: change from the reference", _change(ds, reference, t)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
