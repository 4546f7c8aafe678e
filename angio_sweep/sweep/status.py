"""What a results folder holds: each run's state (completed, failed, running, missing, corrupt) and the
report of ``angio-sweep status``."""

from __future__ import annotations

from pathlib import Path

from .folder import ANALYSIS_DIR, FIGURES_DIR
from .index import INDEX, RunIndex
from .integrity import UNVERIFIED
from .locks import LOCK_SUFFIX, LOCKS_DIR, STALE_AFTER, RunLocks
from .runfile import CORRUPT, INTEGRITY_KEY
from .runlog import read_log


def sweep_states(
    folder, runs, stale_after: float = STALE_AFTER, verify: bool = False, reread: bool = False, findings=None
) -> dict[str, dict]:
    """Per run id: {"state": completed | failed | running | missing | corrupt, ...status attributes, "holder"}.

    From the run index where it describes the files there (``index``), else from
    the files, which are then indexed (best effort). ``verify``: a result not read
    back whole before is read back now (``runfile.check_run``), so that a damaged
    or truncated file is "corrupt"; else attributes only, and a file that cannot
    be opened counts as missing. ``reread``: ignore the index: every file is read back whole and the index
    rebuilt from the files (``RunIndex.verify_against_files``; what it said wrongly goes to ``findings``,
    a list, if given), so that ``run`` acts on what was found.
    """
    folder = Path(folder)
    locks_dir = folder / LOCKS_DIR
    locks = RunLocks(folder, stale_after) if locks_dir.is_dir() else None
    claimed = {p.name[: -len(LOCK_SUFFIX)] for p in locks_dir.glob(f"*{LOCK_SUFFIX}")} if locks else set()
    index = RunIndex(folder)
    rids = [run["run_id"] if isinstance(run, dict) else run.run_id for run in runs]
    known: dict[str, dict | None] = {}
    if index.rejected and findings is not None and not reread:  # (reread: verify_against_files says so)
        findings.append(f"{INDEX}: {index.rejected} edited or damaged line(s) ignored (their check failed)")
    if reread:
        verify = True
        try:
            known, found = index.verify_against_files(rids)
        except OSError as err:  # a read-only folder: found, but the index cannot be rebuilt
            known, found = {}, [f"{index.path}: cannot be rebuilt ({err.strerror or err})"]
        if findings is not None:
            findings.extend(found)
    states = ("completed", "failed", CORRUPT) if verify else ("completed", "failed")
    out = {}
    for rid in rids:
        status = (known[rid] if rid in known else index.status(rid, verify=verify)) or {}
        state = status.get("status") if status.get("status") in states else "missing"
        holder = locks.is_locked(rid) if rid in claimed else None  # one listing, not a lookup per run
        if state in ("missing", CORRUPT) and holder is not None:  # being computed (again)
            state = "running"
        out[rid] = {**status, "state": state, "holder": holder}
    index.try_flush()
    return out


def state_reason(state: dict) -> str:
    """Why a run of ``sweep_states`` is in its state, in words: a failure's reason (on one line), a corrupt
    file's, or who holds a running one; '' for the others. ``status`` and the report both say it so."""
    if state["state"] == "failed":
        return " ".join(str(state.get("failure_reason", "")).split())
    if state["state"] == CORRUPT:
        return str(state.get("corrupt_reason", ""))
    if state["state"] == "running":
        holder = state.get("holder") or {}
        if "pid" in holder or "host" in holder:
            return f"claimed by pid {holder.get('pid')} on {holder.get('host')} since {holder.get('time')}"
        return "an unreadable lock file: being written, or garbage taken over once unchanged for a minute"
    return ""


def status_lines(folder: Path, manifest: dict, reread: bool = False) -> list[str]:
    """The report of ``angio-sweep status`` on a results folder: counts, the failed, running and corrupt runs,
    files of no run, derived files, the last event. ``reread``: ignore the run index (``sweep_states``)."""
    out = []
    # every result read back once (damaged files are found), then from the index while unchanged
    findings: list[str] = []
    states = sweep_states(folder, manifest["runs"], verify=True, reread=reread, findings=findings)
    counts: dict[str, int] = {}
    for state in states.values():
        counts[state["state"]] = counts.get(state["state"], 0) + 1
    out.append(
        f"{folder}/: experiment {manifest['experiment']}, {len(manifest['runs'])} "
        f"run{'s' * (len(manifest['runs']) != 1)} over "
        f"{' x '.join(f'{d} {n}' for d, n in zip(manifest['dims'], manifest['shape'])) or 'no axes'}"
    )
    out.append(
        "  "
        + ", ".join(f"{counts.get(k, 0)} {k}" for k in ("completed", "failed", "running", "missing"))
        + (f", {counts['corrupt']} corrupt ('run' computes them again)" if counts.get("corrupt") else "")
    )
    for run in manifest["runs"]:
        state = states[run["run_id"]]
        coords = " ".join(f"{k}={v}" for k, v in run["coords"].items()) or "-"
        reason = state_reason(state)
        if state["state"] == "corrupt":
            out.append(f"  corrupt  {run['run_id']}  {coords}  {reason}")
        elif state["state"] == "failed":
            out.append(f"  failed   {run['run_id']}  {coords}  at step {state.get('failure_step', '?')}: {reason}")
        elif state["state"] == "running":
            out.append(f"  running  {run['run_id']}  {coords}  ({reason})")
    unverified = sum(1 for state in states.values() if state.get(INTEGRITY_KEY) == UNVERIFIED)
    if unverified:
        out.append(
            f"  {unverified} result file{'s' * (unverified != 1)} without an attribute digest (written before "
            "angio-sweep 0.6.0): readable, unverified"
        )
    if reread or findings:
        out.append(
            f"  {INDEX} rebuilt from the run files: {len(findings)} finding{'s' * (len(findings) != 1)}"
            + "".join(f"\n    {line}" for line in findings)
        )
    known = {f"{r['run_id']}.nc" for r in manifest["runs"]}
    others = sorted(p.name for p in folder.glob("*.nc") if p.name not in known)
    if others:
        out.append(
            f"  {len(others)} result file{'s' if len(others) != 1 else ''} not in this sweep (an earlier "
            f"configuration?): {', '.join(others[:5])}{' ...' if len(others) > 5 else ''}"
        )
    derived = _derived_files(folder)
    if derived:
        out.append(f"  derived (not runs): {derived}")
    events = read_log(folder)
    if events:
        last = events[-1]
        out.append(f"  last event: {last.get('event')} at {last.get('time')} ({len(events)} events in the run log)")
    return out


def _derived_files(folder: Path) -> str:
    """What a folder holds beside its runs: the tables in analysis/, the count of figures/."""
    parts = []
    tables = sorted(p.name for p in (folder / ANALYSIS_DIR).glob("*") if not p.name.startswith("."))
    if tables:
        parts.append(f"{ANALYSIS_DIR}/ ({', '.join(tables)})")
    figures = [p for p in (folder / FIGURES_DIR).glob("*") if p.is_file()]
    if figures:
        parts.append(f"{FIGURES_DIR}/ ({len(figures)} file{'s' if len(figures) != 1 else ''})")
    return "; ".join(parts)
