"""Which mutants a module gets: cosmic-ray's ``init`` in the module's session, then the operators kept
(``OPERATORS``), the mutants inside annotations dropped (never evaluated) and the seeded sample."""

from __future__ import annotations

import ast
import json
import os
import random
import shlex
import subprocess
import sys
from pathlib import Path

from mapping import OPERATORS, PKG
from sessions import Session


def annotation_lines(path: Path) -> set[tuple[int, int, int, int]]:
    """Spans of the module's annotations: with ``from __future__ import annotations`` they are never
    evaluated, so a mutant there (``str | None`` into ``str & None``) is equivalent by construction."""
    tree = ast.parse(path.read_text())
    if not any(
        isinstance(n, ast.ImportFrom) and n.module == "__future__" and any(a.name == "annotations" for a in n.names)
        for n in tree.body
    ):
        return set()
    spans: list[ast.expr] = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.returns is not None:
            spans.append(node.returns)
        elif isinstance(node, ast.arg) and node.annotation is not None:
            spans.append(node.annotation)
        elif isinstance(node, ast.AnnAssign):
            spans.append(node.annotation)
    return {(n.lineno, n.col_offset, n.end_lineno or n.lineno, n.end_col_offset or 0) for n in spans}


def in_annotation(spec, spans: set) -> bool:
    (l0, c0), (l1, c1) = spec.start_pos, spec.end_pos
    return any((a, b) <= (l0, c0) and (l1, c1) <= (c, d) for a, b, c, d in spans)


def cosmic_ray(*args, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    exe = Path(sys.executable).with_name("cosmic-ray")
    return subprocess.run([str(exe), *args], cwd=cwd, env=env, capture_output=True, text=True)


def write_config(path: Path, module: str, timeout: float, pytest: list[str]) -> None:
    path.write_text(
        "[cosmic-ray]\n"
        f"module-path = {json.dumps(module)}\n"
        f"timeout = {timeout:.0f}\n"
        "excluded-modules = []\n"
        f"test-command = {json.dumps(shlex.join(pytest))}\n"
        '[cosmic-ray.distributor]\nname = "local"\n'
    )


def select(session: Session, config: Path, env: dict, args) -> None:
    """``cosmic-ray init``, then the operators and the sample kept (once per session)."""
    from cosmic_ray.work_db import WorkDB, use_db

    session.db.unlink(missing_ok=True)
    done = cosmic_ray("init", str(config), str(session.db), cwd=session.scratch, env=env)
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray init failed for {session.module}:\n{done.stderr[-3000:]}")
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        generated = db.num_work_items
        items = [w for w in db.work_items if w.mutations[0].operator_name in OPERATORS]
        spans = annotation_lines(session.scratch / session.module)
        in_annotations = sum(in_annotation(w.mutations[0], spans) for w in items)
        items = [w for w in items if not in_annotation(w.mutations[0], spans)]
        selected = len(items)
        if args.max_mutants and len(items) > args.max_mutants:
            items = sorted(random.Random(args.seed).sample(items, args.max_mutants), key=lambda w: w.job_id)
        db.clear()
        db.add_work_items(items)
    session.meta.update(
        module=session.module,
        generated=generated,
        selected=selected,
        annotations=in_annotations,
        max_mutants=args.max_mutants,
        seed=args.seed,
        selected_ids=[w.job_id for w in items],
        cpu_s=0.0,
        wall_s=0.0,
    )


def count_module(key: str, root: Path, scratch: Path) -> dict:
    """``--count``: the module's mutants of the selected operators, in a throwaway session."""
    from cosmic_ray.work_db import WorkDB, use_db

    module = f"{PKG}/{key}"
    config, db_path = scratch / "count.toml", scratch / "count.sqlite"
    db_path.unlink(missing_ok=True)
    write_config(config, module, 60.0, ["true"])
    done = cosmic_ray("init", str(config), str(db_path), cwd=root, env=dict(os.environ))
    if done.returncode != 0:
        raise SystemExit(f"cosmic-ray init failed for {module}:\n{done.stderr[-3000:]}")
    with use_db(str(db_path), WorkDB.Mode.open) as db:
        items = [w for w in db.work_items if w.mutations[0].operator_name in OPERATORS]
        spans = annotation_lines(root / module)
        in_annotations = sum(in_annotation(w.mutations[0], spans) for w in items)
        generated = db.num_work_items
    return {
        "module": module,
        "generated": generated,
        "selected": len(items) - in_annotations,
        "annotations": in_annotations,
    }
