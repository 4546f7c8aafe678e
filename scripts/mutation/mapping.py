"""What a mutation run mutates and how: the module -> tests map, the pytest options per module, the goals
and the operators kept (see run.py and docs/mutation.md)."""

from __future__ import annotations

import sys
from pathlib import Path

PKG = "angio_sweep"

# source module -> the tests that exercise it, fastest and most precise first
_KERNELS = ["tests/model/test_field_kernels.py", "tests/model/test_multigrid.py"]
_CH = ["tests/model/test_cahn_hilliard.py", "tests/model/test_convergence.py"]
_STORAGE = ["tests/sweep/test_storage.py", "tests/sweep/test_integrity.py", "tests/sweep/test_index.py"]
_RUNNER = ["tests/sweep/test_locks.py", "tests/sweep/test_lock_faults.py", "tests/sweep/test_runner.py"]
TESTS: dict[str, list[str]] = {
    # model/: the numerics (mutated with the JIT off, see environ)
    "model/stencil.py": ["tests/model/test_known_stencils.py", *_KERNELS],
    "model/bilaplacian.py": ["tests/model/test_known_stencils.py", *_KERNELS, "tests/model/test_cahn_hilliard.py"],
    "model/implicit_system.py": _KERNELS,
    "model/cg.py": _KERNELS,
    "model/vcycle.py": ["tests/model/test_multigrid.py", "tests/model/test_field_kernels.py"],
    "model/multigrid.py": ["tests/model/test_multigrid.py", "tests/model/test_field_kernels.py"],
    "model/field_kernels.py": [*_KERNELS, "tests/model/test_cahn_hilliard.py"],
    "model/kernel_h.py": ["tests/model/test_field_kernels.py", "tests/model/test_support.py"],
    "model/compiled.py": _KERNELS,
    "model/compile_watch.py": ["tests/sweep/test_progress.py"],
    "model/settings.py": [
        "tests/model/test_known_stencils.py",
        *_KERNELS,
        "tests/model/test_stability.py",
        "tests/model/test_convergence.py",
    ],
    "model/pde.py": ["tests/model/test_field_kernels.py", *_CH],
    "model/solvers.py": [*_KERNELS, "tests/model/test_cahn_hilliard.py", "tests/model/test_stability.py"],
    "model/params.py": [
        "tests/model/test_field_kernels.py",
        "tests/model/test_dimensions.py",
        "tests/model/test_convergence.py",
    ],
    "model/verification.py": _CH,
    "model/second_order.py": ["tests/model/test_time_order.py", *_KERNELS],
    "model/step_parts.py": ["tests/bench/test_profiling.py"],
    "model/cell_kernels.py": [
        "tests/model/test_cell_reference.py",
        "tests/model/test_cell_terms.py",
        "tests/model/test_walls.py",
        "tests/model/test_cells.py",
    ],
    "model/cell_reference.py": ["tests/model/test_cell_reference.py"],
    "model/cells.py": [
        "tests/model/test_grid_geometry.py",
        "tests/model/test_cell_terms.py",
        "tests/model/test_noise.py",
        "tests/model/test_walls.py",
        "tests/model/test_cell_reference.py",
        "tests/model/test_cells.py",
    ],
    "model/coupling.py": [
        "tests/model/test_stability.py",
        "tests/model/test_cells.py",
        "tests/model/test_reductions.py",
    ],
    # sweep/: the machinery (JIT on, compiled once per module by the baseline run)
    "sweep/atomic.py": ["tests/sweep/test_atomic.py", "tests/sweep/test_storage.py", "tests/sweep/test_integrity.py"],
    "sweep/runfile.py": _STORAGE,
    "sweep/folder.py": [*_STORAGE, "tests/sweep/test_manifest_check.py"],
    "sweep/index.py": ["tests/sweep/test_index.py", "tests/sweep/test_runner.py"],
    "sweep/manifest_check.py": ["tests/sweep/test_manifest_check.py"],
    "sweep/status.py": ["tests/sweep/test_status.py", "tests/sweep/test_index.py", "tests/sweep/test_integrity.py"],
    "sweep/locks.py": ["tests/sweep/test_lock_times.py", *_RUNNER],
    "sweep/options.py": [
        "tests/sweep/test_options.py",
        "tests/sweep/test_lock_faults.py",
        "tests/sweep/test_runner.py",
    ],
    "sweep/triage.py": ["tests/sweep/test_integrity.py", "tests/sweep/test_index.py", "tests/sweep/test_runner.py"],
    "sweep/runner.py": _RUNNER,
    "sweep/runlog.py": ["tests/sweep/test_runlog.py", "tests/sweep/test_runner.py", "tests/sweep/test_locks.py"],
    "sweep/compute.py": ["tests/sweep/test_runner.py", "tests/sweep/test_storage.py", "tests/sweep/test_progress.py"],
    "sweep/backends.py": ["tests/sweep/test_runner.py", "tests/sweep/test_lock_faults.py"],
    "sweep/progress.py": ["tests/sweep/test_progress.py", "tests/sweep/test_estimate.py"],
    "sweep/estimate.py": [
        "tests/sweep/test_estimate_values.py",
        "tests/sweep/test_estimate_known.py",
        "tests/sweep/test_estimate.py",
    ],
    "sweep/plan.py": ["tests/sweep/test_plan_limits.py", "tests/sweep/test_plan.py", "tests/config/test_experiment.py"],
    "sweep/designs.py": [
        "tests/sweep/test_designs.py",
        "tests/analysis/test_known_values.py",
        "tests/analysis/test_sensitivity.py",
    ],
    "sweep/experiment.py": [
        "tests/sweep/test_plan.py",
        "tests/config/test_experiment.py",
        "tests/cli/test_input_faults.py",
    ],
    "sweep/measurable.py": ["tests/cli/test_input_faults.py", "tests/analysis/test_sensitivity.py"],
    "sweep/explore.py": ["tests/analysis/test_sensitivity.py", "tests/cli/test_input_faults.py"],
    "sweep/provenance.py": ["tests/config/test_experiment.py", "tests/sweep/test_runner.py"],
    "sweep/study.py": ["tests/analysis/test_studies.py"],
    "sweep/coordinate_labels.py": ["tests/sweep/test_trust.py", *_STORAGE],
    "sweep/derived.py": ["tests/sweep/test_trust.py", "tests/analysis/test_derived_files.py"],
    "sweep/folder_errors.py": ["tests/sweep/test_trust.py", *_STORAGE],
    "sweep/integrity.py": ["tests/sweep/test_integrity.py", "tests/sweep/test_trust.py"],
    "sweep/invocation.py": ["tests/cli/test_multirun.py"],
    "sweep/multirun.py": ["tests/cli/test_multirun.py"],
    "sweep/probe.py": ["tests/sweep/test_probe.py", "tests/sweep/test_integrity.py"],
    "sweep/probe_child.py": ["tests/sweep/test_probe.py", "tests/sweep/test_integrity.py"],
    "sweep/netcdf_write.py": _STORAGE,
    # simulation/: one run from a configuration
    "simulation/inputs.py": ["tests/model/test_cell_terms.py", "tests/model/test_cells.py"],
    "simulation/simulate.py": [
        "tests/model/test_cells.py",
        "tests/model/test_reductions.py",
        "tests/model/test_scenes.py",
        "tests/model/test_stability.py",
    ],
    "simulation/dataset.py": ["tests/model/test_reductions.py", "tests/sweep/test_storage.py"],
    "simulation/pypde_trackers.py": ["tests/model/test_pypde_trackers.py"],
    # analysis/: what is computed from the runs
    "analysis/workprecision/orders.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/workprecision/build.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/workprecision/table.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/workprecision/suggest.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/workprecision/__init__.py": ["tests/analysis/test_studies.py"],
    "analysis/errors.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/stability.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/study_tables.py": ["tests/analysis/test_studies.py"],
    "analysis/labels.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_studies.py"],
    "analysis/sensitivity.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_sensitivity.py"],
    "analysis/metrics.py": [
        "tests/analysis/test_known_values.py",
        "tests/analysis/test_metrics.py",
        "tests/analysis/test_ensemble.py",
    ],
    "analysis/skeleton.py": ["tests/analysis/test_known_values.py", "tests/analysis/test_metrics.py"],
    "analysis/ensemble.py": ["tests/analysis/test_ensemble.py"],
    "analysis/scalars.py": [
        "tests/analysis/test_known_values.py",
        "tests/analysis/test_metrics.py",
        "tests/cli/test_input_faults.py",
    ],
    "analysis/claims.py": ["tests/analysis/test_claims.py"],
    "analysis/workprecision/shipped.py": ["tests/analysis/test_shipped_tables.py", "tests/analysis/test_studies.py"],
    "analysis/costs.py": ["tests/analysis/test_costs_thresholds.py"],
    "analysis/thresholds.py": ["tests/analysis/test_costs_thresholds.py"],
    "analysis/divergence.py": ["tests/analysis/test_divergence.py"],
    "analysis/goals.py": ["tests/analysis/test_goals.py"],
    "analysis/goal_costs.py": ["tests/analysis/test_goals.py", "tests/bench/test_goal_costs.py"],
    "analysis/selection.py": ["tests/cli/test_sel.py"],
}
# the compile-time helpers only make sense compiled
JIT_ON = {"model/compiled.py", "model/compile_watch.py"}
# pytest options per module (e.g. leave out tests that only re-prove what a faster one did)
# The runner tests that start processes (kill -9 and resume, dask clusters, two CLI runners) take minutes
# each; per mutant they cost more than they add to tests/sweep/test_locks.py, which plays the other runner
# in-process. They still run in CI.
_IN_PROCESS = ["-m", "not slow", "-k", "not kill_9 and not dask and not local_workers and not two_runners"]
PYTEST_EXTRA: dict[str, list[str]] = {
    key: _IN_PROCESS for key in TESTS if key.startswith("sweep/") or key.startswith("simulation/")
}
PYTEST_EXTRA.update({key: ["-m", "not slow"] for key in TESTS if key.startswith("analysis/")})
# with the JIT off the kernels are plain Python: the test that they are compiled cannot pass
PYTEST_EXTRA.update(
    {
        key: ["-m", "not slow", "-k", "not test_every_kernel_is_compiled"]
        for key in TESTS
        if key.startswith("model/") and key not in JIT_ON
    }
)
GOALS = {
    "model/": 0.95,
    "sweep/": 0.90,
    "simulation/": 0.90,
    "analysis/": 0.90,
}  # killed / (mutants - equivalent - incompetent)

_CMP = "core/ReplaceComparisonOperator_"
_BIN = "core/ReplaceBinaryOperator_"
OPERATORS = [
    # a comparison into its boundary neighbour and into its negation
    *(
        _CMP + p
        for p in (
            "Eq_NotEq",
            "NotEq_Eq",
            "Lt_LtE",
            "Lt_GtE",
            "LtE_Lt",
            "LtE_Gt",
            "Gt_GtE",
            "Gt_LtE",
            "GtE_Gt",
            "GtE_Lt",
            "Is_IsNot",
            "IsNot_Is",
        )
    ),
    # an arithmetic operator into its inverse (and // and % into each other)
    *(
        _BIN + p
        for p in (
            "Add_Sub",
            "Sub_Add",
            "Mul_Div",
            "Div_Mul",
            "FloorDiv_Div",
            "Mod_FloorDiv",
            "Pow_Mul",
            "BitOr_BitAnd",
            "BitAnd_BitOr",
        )
    ),
    "core/ReplaceUnaryOperator_USub_UAdd",
    "core/ReplaceUnaryOperator_Delete_Not",
    "core/AddNot",
    "core/ReplaceTrueWithFalse",
    "core/ReplaceFalseWithTrue",
    "core/ReplaceAndWithOr",
    "core/ReplaceOrWithAnd",
    "core/ReplaceBreakWithContinue",
    "core/ReplaceContinueWithBreak",
    "core/NumberReplacer",
    "core/ZeroIterationForLoop",
    "core/ExceptionReplacer",
    # left out: RemoveDecorator (with the JIT off, removing @njit is equivalent by construction),
    # VariableReplacer / VariableInserter (mostly type errors: incompetent, not informative)
]


def module_key(arg: str) -> str:
    """'sweep/locks.py', 'angio_sweep/sweep/locks.py', 'sweep.locks' -> 'sweep/locks.py'."""
    key = arg.removeprefix(f"{PKG}/").removeprefix(f"{PKG}.")
    if not key.endswith(".py"):
        key = key.replace(".", "/") + ".py"
    if key not in TESTS:
        sys.exit(f"no tests mapped for {arg!r}; known modules: {', '.join(TESTS)}")
    return key


def expand(args: list[str]) -> list[str]:
    """Module arguments, where a folder ('model/', 'sweep') stands for its mapped modules in map order."""
    keys: list[str] = []
    for arg in args:
        folder = arg.removeprefix(f"{PKG}/").rstrip("/") + "/"
        inside = [k for k in TESTS if k.startswith(folder)]
        keys += inside if inside and not arg.endswith(".py") else [module_key(arg)]
    return list(dict.fromkeys(keys))


def unmapped(root: Path) -> list[str]:
    """Modules of the mapped packages that the map misses (a restructure adds or renames them); an
    ``__init__.py`` counts only when it defines something."""
    folders = {k.split("/")[0] for k in TESTS}
    found = {str(p.relative_to(root / PKG)) for f in folders for p in (root / PKG / f).rglob("*.py")}
    return sorted(
        k for k in found - set(TESTS) if not k.endswith("__init__.py") or "def " in (root / PKG / k).read_text()
    )
