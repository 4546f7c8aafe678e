"""A module's mutation session and what it says: cosmic-ray's database and ``meta.json`` in
``<sessions>/<module>/``, the outcome of each mutant (killed, survived, timeout, equivalent, incompetent) and
the reports (``report.md``, ``report.json``) written from them."""

from __future__ import annotations

import hashlib
import json
import os
import random
import shutil
import tomllib
from pathlib import Path

from mapping import PKG, TESTS
from worker import NOT_EXECUTED

HERE = Path(__file__).resolve().parent


class Session:
    """One module's mutation session, kept in ``<sessions>/<module>/``: cosmic-ray's database (``session.sqlite``,
    one row per mutant and its result, written as each mutant finishes), ``meta.json`` (the selection, the
    baselines, the timeouts, the CPU time spent) and the scratch copy the mutants are written into (rebuilt
    at every start). Running the same command again continues with the mutants that have no result."""

    def __init__(self, sessions: Path, key: str):
        self.key = key
        self.module = f"{PKG}/{key}"
        self.dir = sessions / key.replace("/", "-").removesuffix(".py")
        self.db = self.dir / "session.sqlite"
        self.meta_path = self.dir / "meta.json"
        self.scratch = self.dir / "scratch"
        self.meta: dict = json.loads(self.meta_path.read_text()) if self.meta_path.exists() else {}

    @property
    def started(self) -> bool:
        return self.db.exists() and bool(self.meta.get("selected_ids"))

    def save(self) -> None:
        tmp = self.meta_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.meta, indent=1))
        tmp.replace(self.meta_path)  # a kill between the two leaves the previous meta, never half of one


def load_equivalents() -> list[dict]:
    path = HERE / "equivalent.toml"
    return tomllib.loads(path.read_text()).get("equivalent", []) if path.exists() else []


def timeouts_of(db) -> list[str]:
    """Job ids whose tests were stopped by the timeout (cosmic-ray records these as killed, output 'timeout')."""
    return [i.job_id for i, r in db.completed_work_items if r.output == "timeout"]


def forget(db, job_ids: list[str]) -> None:
    """Drop these results, so that ``cosmic-ray exec`` runs the mutants again (WorkDB has no public call)."""
    from cosmic_ray.work_db import WorkResultStorage

    with db._session_maker.begin() as s:  # noqa: SLF001
        s.query(WorkResultStorage).filter(WorkResultStorage.job_id.in_(job_ids)).delete(synchronize_session=False)


def pending_ids(session: Session, seed: int) -> list[str]:
    """The mutants without a result, in one seeded order that every resumption follows: the mutants done
    at any moment are a random sample of the module's, so a partial score estimates the whole one."""
    from cosmic_ray.work_db import WorkDB, use_db

    with use_db(str(session.db), WorkDB.Mode.open) as db:
        done = {job_id for job_id, _ in db.results}
    order = sorted(session.meta["selected_ids"])
    random.Random(seed).shuffle(order)
    return [j for j in order if j not in done]


def classify(item, result, source: list[str], module: str, equivalents: list[dict]) -> tuple[str, dict]:
    spec = item.mutations[0]
    line = spec.start_pos[0]
    text = source[line - 1].strip() if 0 < line <= len(source) else ""
    entry = {
        "line": line,
        "operator": spec.operator_name,
        "occurrence": spec.occurrence,
        "col": spec.start_pos[1],
        "source": text,
        "diff": result.diff or "",
        "output": result.output if result.output == NOT_EXECUTED else "",
        "job_id": item.job_id,
    }
    outcome = result.test_outcome.value if result.test_outcome else "incompetent"  # the worker failed
    if outcome == "killed" and result.output == "timeout":  # stopped by the timeout: not a kill
        return "timeout", entry
    if outcome == "killed":
        return "killed", entry
    if outcome == "incompetent" or result.worker_outcome.value != "normal":
        return "incompetent", entry
    reason = next(
        (
            e["reason"]
            for e in equivalents
            if e["module"] == module and e["operator"] == spec.operator_name and e["source"].strip() == text
        ),
        None,
    )
    return ("equivalent", {**entry, "reason": reason}) if reason else ("survived", entry)


def summarise(session: Session, equivalents: list[dict], root: Path | None = None) -> dict:
    """The module's counts so far, read from its session (safe while ``cosmic-ray exec`` writes to it)."""
    from cosmic_ray.work_db import WorkDB, use_db

    # the module's source (the scratch copy's, else the tree's: a session taken over has no scratch copy yet)
    path = session.scratch / session.module
    source = (path if path.exists() or root is None else root / session.module).read_text().splitlines()
    counts = dict.fromkeys(("killed", "timeout", "survived", "equivalent", "incompetent"), 0)
    listed: dict[str, list[dict]] = {"survived": [], "equivalent": [], "timeout": []}
    with use_db(str(session.db), WorkDB.Mode.open) as db:
        total = db.num_work_items
        for item, result in db.completed_work_items:
            kind, entry = classify(item, result, source, session.module, equivalents)
            counts[kind] += 1
            if kind in listed:
                listed[kind].append(entry)
    done = sum(counts.values())
    tested = len(session.meta.get("durations", {}))  # by this driver (a session taken over: its own only)
    scored = counts["killed"] + counts["survived"]  # timeouts, equivalents and incompetents left out
    meta = session.meta
    return {
        "module": session.module,
        "tests": meta.get("tests", []),
        "generated": meta.get("generated", 0),
        "selected": meta.get("selected", 0),
        "annotations": meta.get("annotations", 0),
        "run": total,
        "done": done,
        "pending": total - done,
        **counts,
        "score": counts["killed"] / scored if scored else 1.0,
        "baseline_s": max(meta.get("baselines_s", [0.0])),
        "timeout_s": max((d[2] for d in meta.get("durations", {}).values()), default=None),
        "retry_timeout_s": meta.get("retry_timeout_s"),
        "exec_s": round(meta.get("wall_s", 0.0), 1),
        "cpu_s": round(meta.get("cpu_s", 0.0), 1),
        "tested_here": tested,
        "not_executed": sum(s["output"] == NOT_EXECUTED for s in listed["survived"]),
        "s_per_mutant": round(meta.get("wall_s", 0.0) / tested, 2) if tested else 0.0,
        "cpu_s_per_mutant": round(meta.get("cpu_s", 0.0) / tested, 2) if tested else 0.0,
        "survivors": listed["survived"],
        "equivalents": listed["equivalent"],
        "timeouts": listed["timeout"],
        "sampled": bool(meta.get("max_mutants") and meta.get("selected", 0) > total),
    }


def markdown(results: list[dict], commit: str) -> str:
    lines = [
        f"Commit {commit}. Score: killed / (killed + survived); timeouts, equivalents and incompetents apart.",
        "",
        "| module | done / mutants | killed | survived | timeout | equivalent | incompetent | score | timeout s | CPU s | CPU s/mutant |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in results:
        state = "" if not r["pending"] else " (partial)"
        lines.append(
            f"| {r['module']}{' (sample)' if r['sampled'] else ''}{state} | {r['done']} / {r['run']} | {r['killed']} | "
            f"{r['survived']} | {r['timeout']} | {r['equivalent']} | {r['incompetent']} | {r['score']:.1%} | "
            f"{r['timeout_s']} | {r['cpu_s']:.0f} | {r['cpu_s_per_mutant']} |"
        )
    for r in results:
        for s in r["survivors"]:
            unrun = " (no focused test executes it)" if s["output"] == NOT_EXECUTED else ""
            lines.append(
                f"- SURVIVED {r['module']}:{s['line']} {s['operator']} #{s['occurrence']}: `{s['source']}`{unrun}"
            )
        for s in r["timeouts"]:
            lines.append(f"- timeout {r['module']}:{s['line']} {s['operator']} #{s['occurrence']}: `{s['source']}`")
        for s in r["equivalents"]:
            lines.append(f"- equivalent {r['module']}:{s['line']} {s['operator']}: `{s['source']}` - {s['reason']}")
    return "\n".join(lines) + "\n"


def report(keys: list[str], args, commit: str) -> list[dict]:
    """Every started session among ``keys``, summarised (``--report``: runs nothing). ``report.md`` and
    ``report.json`` cover every started session of the folder (two runs on other modules may share it)."""
    equivalents = load_equivalents()
    results = []
    for key in [*keys, *(k for k in TESTS if k not in keys)]:
        session = Session(args.sessions, key)
        if session.started and ((session.scratch / session.module).exists() or (args.root / session.module).exists()):
            results.append(summarise(session, equivalents, args.root))
    write_reports(results, args.sessions, commit)
    return [r for r in results if r["module"].removeprefix(f"{PKG}/") in keys]


def write_reports(results: list[dict], out: Path, commit: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, text in (("report.json", json.dumps(results, indent=1)), ("report.md", markdown(results, commit))):
        tmp = out / f".{name}.tmp-{os.getpid()}"
        tmp.write_text(text)
        tmp.replace(out / name)  # a reader (or the other run) never sees half a report


def source_digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def recheck(keys: list[str], args) -> None:
    """``--recheck``: the survivors (not listed as equivalent) and timeouts of these modules lose their result,
    so that the run tests them again, each against every focused test of the tree now (new tests kill old
    survivors); killed mutants keep theirs."""
    from cosmic_ray.work_db import WorkDB, use_db

    equivalents = load_equivalents()
    for key in keys:
        session = Session(args.sessions, key)
        if not session.started:
            continue
        source = (args.root / session.module).read_text().splitlines()
        with use_db(str(session.db), WorkDB.Mode.open) as db:
            again = [
                item.job_id
                for item, result in db.completed_work_items
                if classify(item, result, source, session.module, equivalents)[0] in ("survived", "timeout")
            ]
            forget(db, again)
        session.meta["recheck"] = sorted(set(session.meta.get("recheck", [])) | set(again))
        session.meta["retried"] = [j for j in session.meta.get("retried", []) if j not in again]
        session.save()
        print(f"{session.module}: {len(again)} survivor(s) and timeout(s) to test again", flush=True)


def reuse(keys: list[str], args) -> None:
    """``--reuse-from DIR --reuse-root ROOT``: a module without a session here takes over DIR's session of it
    when its source is byte for byte ROOT's (the same mutants, the same lines); its survivors and timeouts are
    then tested again against this tree's tests (``recheck``)."""
    taken = []
    for key in keys:
        old, new = Session(args.reuse_from, key), Session(args.sessions, key)
        if new.started or not old.started:
            continue
        if source_digest(args.reuse_root / old.module) != source_digest(args.root / new.module):
            continue
        new.dir.mkdir(parents=True, exist_ok=True)
        shutil.copy2(old.db, new.db)
        meta = {k: v for k, v in old.meta.items() if k not in ("durations", "baselines_s", "timeout_s")}
        new.meta = {**meta, "reused_from": str(args.reuse_from), "cpu_s": 0.0, "wall_s": 0.0, "durations": {}}
        new.meta["source_sha256"] = source_digest(args.root / new.module)
        new.save()
        taken.append(key)
        print(f"{new.module}: session taken over from {args.reuse_from}", flush=True)
    recheck(taken, args)
