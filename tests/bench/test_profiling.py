"""The profiling benchmarks (bench.stepping, phases, guess, solvers) run end to end on small grids.

Smoke tests in the manner of py-pde's tests/test_examples.py: each command's ``main`` runs with small
arguments and prints its figures; with ``explicit_safety = 0`` the whole support is implicit, so the
solve, its parts and (with a low ``min_points``) the V-cycle all run.
"""

from __future__ import annotations

import numpy as np
import pytest

from angio_sweep.bench import guess, phases, solvers, stepping

IMPLICIT = {"explicit_safety": 0.0}  # every support point implicit: CG runs on a coarse grid


def test_a_saved_state_restarts_the_same_run(tmp_path, capsys):
    assert stepping.main([str(tmp_path / "s"), "0.004", "0.008", "--n", "32"]) == 0
    assert "t = 0.008: 2 steps" in capsys.readouterr().out
    half = stepping.tumour(32, stepping.load_state(tmp_path / "s_t0.004.npz"))
    half.advance(2)
    whole = stepping.load_state(tmp_path / "s_t0.008.npz")
    np.testing.assert_array_equal(half.f3, whole["f"])
    np.testing.assert_array_equal(half.cells.x, whole["x"])
    assert half.cells.steps == whole["steps"] == 4


def test_the_phases_add_up_and_every_part_of_the_solve_runs():
    run = stepping.tumour(48, stepper=IMPLICIT, preconditioner="multigrid", threaded=False)
    run.advance(2)
    r = phases.phase_times(run, 2, multigrid=True, threaded=False, mg_min_points=1)
    assert r["implicit"] > 0 and r["cg_per_step"] > 0 and r["mg_builds"] >= 1
    assert all(v >= 0 for v in r["seconds"].values())
    text = phases.report(r, 48, 0.0, True, False, run.cells.support_margin)
    assert "1 V-cycle" in text and "TOTAL" in text


def test_phases_command_prints_a_table(capsys):
    assert phases.main(["32", "none", "2", "--jacobi", "--margin", "0", "--h-tol", "1e-8"]) == 0
    out = capsys.readouterr().out
    assert "jacobi" in out and "support builds" in out and "ms/step" in out


def test_each_guess_is_scored_on_the_implicit_set():
    run = stepping.tumour(48, stepper=IMPLICIT, threaded=False, initial_guess="three-step")
    errors, bouncing = guess.prediction_errors(run, 6)
    assert set(errors) == set(guess.PREDICTORS) and all(np.isfinite(e) and e >= 0 for e in errors.values())
    with pytest.raises(ValueError, match="at least 4"):
        guess.prediction_errors(run, 3)


def test_solver_variants_are_compared_from_one_state(tmp_path, capsys):
    assert stepping.main([str(tmp_path / "s"), "0.004", "--n", "32"]) == 0
    state = str(tmp_path / "s_t0.004.npz")
    assert solvers.main([state, "2", "jacobi", "mg-x:K=10:deg=2", "jacobi-3:rtol=1e-9"]) == 0
    out = capsys.readouterr().out
    assert "mg-x:K=10:deg=2" in out and "against jacobi: max |df|" in out
    with pytest.raises(SystemExit):
        solvers.main([state, "2", "cholesky"])
