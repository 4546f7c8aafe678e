"""Work-precision studies: the table of a finished study's runs, errors against references, ``suggest``.

- ``table``: the table's format: its names, selections of rows and values, reading and writing;
- ``build``: the table built from the run files of a study's folder;
- ``orders``: fitted orders and the convergence evidence of the reference;
- ``suggest``: the work-precision front, the cheapest run that meets a tolerance, the total-error table;
- ``shipped``: the tables shipped with the package (``data/reference/``), read and written.

The runs are the study's sweep (``sweep.study``), run by the sweep runner
like any other: resumable, a failed run kept as a result with its step and
reason. This package only reads them (``study_tables`` writes the table to the
folder's ``analysis/``).

Cost is measured inside the run: a progress callback stamps the clock at
every step (``sweep.compute.RunClock``), and the run file gets ``elapsed(time)``, the compute time from
step 0 to each field snapshot. That excludes set-up and py-pde's compilation
(10-30 s per run for its stock solvers, none for this project's cached
kernels) and gives the cost of reaching an early time from a long run.

The results table (``workprecision.nc``, and the same as ``workprecision.csv``)
has one row per planned run (dimension ``row``) and the error times
(dimension ``time``):

    role, method, stepper, solver, dt, field_dt, substeps, grid, points, dx,
    t_end, run_id, status, failure_kind, failure_reason, failure_step,
    failure_time, wall_time, solver_time, tracker_time, compile_time,
    cpu_time                                                            (row)
    compute_time, field_l2, field_max, cells_rms, vessel_area           (row, time)
    field_l2_grid, field_max_grid, cells_rms_grid, vessel_area_grid     (row, time)

``compute_time`` is wall-clock time (what a user waits; py-pde's numba
operators may use both cores on grids of 256 x 256 and more, this project's
kernels one); ``cpu_time`` is the process CPU time of the run's steps
(``compute_cpu_time``; files without it: py-pde's profiler, solver + tracker),
which counts every thread and is less sensitive to other load on the machine.
Neither counts numba's compilation.

Errors without a suffix are against the study's reference (finest grid and
dt: the total error); ``_grid`` ones against the same-grid reference at the
reference's dt (the time-discretisation error alone). Attributes: study,
scene, noise, reference, t_end, the convergence evidence of the reference
(``convergence_summary``) and the study file's text.
"""

from .build import build_table
from .orders import (
    convergence_evidence,
    convergence_summary,
    evidence_text,
    fit_order,
    reference_error,
    reference_relative_order,
    reference_space_error,
    spatial_sequence,
)
from .suggest import has_time, pareto_front, suggest, time_at_error, total_error_text, write_total_error
from .table import (
    CSV_NAME,
    FORMAT,
    MUCH_LESS,
    TABLE_NAME,
    TOTAL_LEVELS,
    TOTAL_NAME,
    charted_total,
    failure_kind,
    read_table,
    read_table_file,
    rows_where,
    to_frame,
    value_at,
    write_table,
    write_table_files,
)

__all__ = [
    "CSV_NAME",
    "FORMAT",
    "MUCH_LESS",
    "TABLE_NAME",
    "TOTAL_LEVELS",
    "TOTAL_NAME",
    "build_table",
    "charted_total",
    "convergence_evidence",
    "convergence_summary",
    "evidence_text",
    "failure_kind",
    "fit_order",
    "has_time",
    "pareto_front",
    "read_table",
    "read_table_file",
    "reference_error",
    "reference_relative_order",
    "reference_space_error",
    "rows_where",
    "spatial_sequence",
    "suggest",
    "time_at_error",
    "to_frame",
    "total_error_text",
    "value_at",
    "write_table",
    "write_table_files",
    "write_total_error",
]
