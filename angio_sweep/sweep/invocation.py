"""One results folder per invocation: ``run FILE`` writes to results/<name>/, ``run FILE --set ... --sweep ...``
to results/<name>+<overrides>/ (as Hydra gives each multirun its own directory).

A folder is one sweep: its manifest, run index, status and ``open_sweep`` describe
exactly the runs of one invocation, and resuming an invocation (the same command
again) finds its folder and its run ids. ``folder_name`` makes the name from the
overrides, readable where it can be (``tumour+params.mu=5``) and unique always
(a digest is appended when characters had to be replaced or the name cut);
``invocation_record`` is what the manifest keeps of the command line, and
``other_invocations`` finds the folders of an experiment's other invocations.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from ..config.overrides import override_arg

_SAFE = re.compile(r"[^A-Za-z0-9._=,+-]")
MAX_SUFFIX = 120  # with the name (at most 100) and a digest: well under a file system's 255 bytes a name
INVOCATION_KEY = "command_line"  # the manifest's record of the invocation (build_manifest)


def _value_text(value) -> str:
    return json.dumps(value, separators=(",", "="), sort_keys=True, default=str)


def _parts(overrides, sweeps) -> list[str]:
    parts = [(key, f"{key}={_value_text(value)}") for key, value in overrides]
    parts += [(axis.key, f"{axis.key}={','.join(t.replace(' ', '') for t in axis.texts)}") for axis in sweeps]
    return [text for _, text in sorted(parts, key=lambda p: p[0])]  # stable: a key given twice keeps its order


SEARCH_SECTION = "explore"  # a search's own settings: its folder is a cache of probes that a finer search reuses


def folder_name(name: str, overrides=(), sweeps=()) -> str:
    """``name`` for the file as written; ``name+key=value+...`` (keys sorted) for an invocation with overrides.

    Overrides of the search's own settings (``explore.bracket``, ``explore.tol``) keep the folder: a search's
    probes are runs that a narrower bracket or a smaller tolerance reuses, and it rewrites its table."""
    overrides = [(key, value) for key, value in overrides if key.split(".")[0].split("[")[0] != SEARCH_SECTION]
    if not overrides and not sweeps:
        return name
    text = "+".join(_parts(overrides, sweeps))
    safe = _SAFE.sub("_", text.replace('"', ""))
    if safe != text or len(safe) > MAX_SUFFIX:
        digest = hashlib.sha256(text.encode()).hexdigest()[:8]
        safe = f"{safe[:MAX_SUFFIX]}-{digest}"
    return f"{name}+{safe}"


def invocation_record(experiment) -> dict:
    """What the manifest keeps of the command line: the --set overrides and --sweep axes, as given."""
    overrides = getattr(experiment, "overrides", ())
    sweeps = getattr(experiment, "sweeps", ())
    return {
        "set": [override_arg(key, value).removeprefix("--set ") for key, value in overrides],
        "sweep": [axis.item for axis in sweeps],
    }


def invocation_args(manifest: dict) -> str:
    """``--set params.mu = 5 --sweep params.M=0,1`` from a manifest ('' for the file as written)."""
    record = manifest.get(INVOCATION_KEY)
    if not isinstance(record, dict):
        return ""
    sets = [f"--set {item}" for item in record.get("set", []) if isinstance(item, str)]
    sweeps = [f"--sweep {item}" for item in record.get("sweep", []) if isinstance(item, str)]
    return " ".join(sets + sweeps)


def other_invocations(folder: Path, manifest: dict, read_manifest) -> list[tuple[Path, dict]]:
    """The folders beside ``folder`` that hold other invocations of the same experiment (name+...), sorted;
    ``read_manifest(folder)`` reads one (``folder.read_manifest``)."""
    folder = Path(folder)
    name = manifest.get("experiment", "")
    base = folder.parent / name
    out = []
    for candidate in sorted([base, *folder.parent.glob(f"{glob_escape(name)}+*")]):
        if candidate.resolve() == folder.resolve() or not (candidate / "sweep.json").is_file():
            continue
        try:
            other = read_manifest(candidate)
        except (OSError, ValueError):
            continue  # a damaged folder is its own status's business
        if other.get("experiment") == name:
            out.append((candidate, other))
    return out


def glob_escape(text: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", text)


def invocation_lines(folder: Path, manifest: dict, read_manifest) -> list[str]:
    """``status``'s lines about invocations: this folder's command line, and the experiment's other folders."""
    lines = []
    if args := invocation_args(manifest):
        lines.append(f"  invocation: {args}")
    others = other_invocations(folder, manifest, read_manifest)
    if others:
        lines.append(f"  other invocations of {manifest.get('experiment')} ('angio-sweep status DIR' on each):")
        for path, other in others:
            n = len(other.get("runs", []))
            lines.append(f"    {path}/  {n} run{'s' * (n != 1)}  {invocation_args(other) or '(the file as written)'}")
    return lines
