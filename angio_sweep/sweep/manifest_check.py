"""The structure of a folder's manifest (sweep.json), checked before anything reads a value from it.

Every reader of a results folder takes its run ids, dims and labels from the
manifest, and builds paths from the run ids: a manifest of the wrong shape
(``"runs": 5``), or a run id such as ``../../elsewhere``, would give a
traceback or a read outside the folder. ``manifest_problem`` says what is wrong
at which key; ``checked_manifest`` raises it as a ValueError naming the file.
Run ids are what ``plan.run_id_of`` makes (RUN_ID): never a path.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from .integrity import CorruptFileError, manifest_digest_problem

RUN_ID = re.compile(r"[0-9a-f]{16}")  # plan.run_id_of: 16 hex digits of a sha256


def _is_int(value) -> bool:
    return type(value) is int


def _run_problem(i: int, run, n_dims: int) -> str | None:
    where = f"'runs[{i}]'"
    if not isinstance(run, dict):
        return f"{where}: expected a table (run_id, index, coords), got {type(run).__name__}"
    rid = run.get("run_id")
    if not isinstance(rid, str) or not RUN_ID.fullmatch(rid):
        return f"'runs[{i}].run_id': expected 16 hexadecimal digits, got {rid!r}"
    index = run.get("index")
    if not isinstance(index, list) or len(index) != n_dims or not all(_is_int(k) and k >= 0 for k in index):
        return f"'runs[{i}].index': expected {n_dims} integers >= 0 (one per dim), got {index!r}"
    if not isinstance(run.get("coords"), dict):
        return f"'runs[{i}].coords': expected a table of labels, got {run.get('coords')!r}"
    return None


def manifest_problem(manifest) -> str | None:
    """What is wrong with the structure of a parsed manifest (first problem, at its key), or None."""
    if not isinstance(manifest, dict):
        return f"expected a JSON object, got {type(manifest).__name__}"
    for key in ("experiment", "experiment_text"):
        if not isinstance(manifest.get(key), str):
            return f"'{key}': expected a string, got {manifest.get(key)!r}"
    dims, shape = manifest.get("dims"), manifest.get("shape")
    if not isinstance(dims, list) or not all(isinstance(d, str) and d for d in dims):
        return f"'dims': expected a list of names, got {dims!r}"
    if not isinstance(shape, list) or len(shape) != len(dims) or not all(_is_int(n) and n >= 0 for n in shape):
        return f"'shape': expected {len(dims)} integers >= 0 (one per dim), got {shape!r}"
    runs = manifest.get("runs")
    if not isinstance(runs, list):
        return f"'runs': expected a list of runs, got {runs!r}"
    if len(runs) != math.prod(shape):
        return f"'runs': expected {math.prod(shape)} runs (shape {shape}), got {len(runs)}"
    for i, run in enumerate(runs):
        if problem := _run_problem(i, run, len(dims)):
            return problem
    if not isinstance(manifest.get("axes", []), list):
        return f"'axes': expected a list, got {manifest.get('axes')!r}"
    coordinates = manifest.get("coordinates", {})
    if not isinstance(coordinates, dict):
        return f"'coordinates': expected a table, got {coordinates!r}"
    for name, values in coordinates.items():
        if not isinstance(values, list) or len(values) != len(runs):
            return f"'coordinates.{name}': expected one value per run ({len(runs)})"
    design = manifest.get("design")
    if design is not None and not isinstance(design, dict):
        return f"'design': expected a table or null, got {design!r}"
    return None


def parse_manifest(data: bytes | str, path: Path, fmt: str) -> dict:
    """The manifest of format ``fmt`` in ``data`` (the file at ``path``), structure checked; else ValueError
    naming the file: not JSON (truncated, damaged), another format, or the wrong structure."""
    try:
        manifest = json.loads(data)
    except (ValueError, RecursionError) as err:  # truncated, damaged, not UTF-8, nested past the parser
        raise ValueError(
            f"{path}: not a readable sweep manifest (truncated or damaged JSON: {err}); "
            f"'angio-sweep run' on the experiment file writes it again"
        ) from None
    if isinstance(manifest, dict) and manifest.get("format") != fmt:
        raise ValueError(f"{path}: not a sweep manifest of this version (format {manifest.get('format')!r})")
    manifest = checked_manifest(manifest, path)
    if problem := manifest_digest_problem(manifest):
        raise CorruptFileError(path, problem, "'angio-sweep run' on the experiment file writes it again")
    return manifest


def checked_manifest(manifest, path: Path) -> dict:
    """``manifest``, if its structure is a manifest's; else ValueError naming ``path`` and the key."""
    if problem := manifest_problem(manifest):
        raise ValueError(
            f"{path}: not a valid sweep manifest: {problem}; 'angio-sweep run' on the experiment file writes it again"
        )
    return manifest
