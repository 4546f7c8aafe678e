"""Where a result came from: code version, git commit, experiment file, sweep coordinates.

``dataset.provenance`` already records the library versions and the host of
the process that simulated; this adds what only the runner knows. Everything
is a netCDF attribute (numbers and strings only).
"""

from __future__ import annotations

import functools
import hashlib
import subprocess
from pathlib import Path

from .._version import __version__
from ..config.overrides import override_text

PACKAGE_DIR = Path(__file__).resolve().parent
# Every result carries the experiment file's text; past this many bytes (of UTF-8) only the start is copied,
# with the sha256 and length of the whole, so that a large file does not multiply into every result.
MAX_TEXT_BYTES = 64 * 1024


def experiment_text_attrs(text: str) -> dict:
    """The file's text (cut at MAX_TEXT_BYTES) with the sha256 and byte length of the whole text."""
    data = text.encode("utf-8")
    kept = data[:MAX_TEXT_BYTES].decode("utf-8", errors="ignore")  # never cut inside a character
    return {
        "experiment_file_text": kept,
        "experiment_file_sha256": hashlib.sha256(data).hexdigest(),
        "experiment_file_bytes": len(data),
        "experiment_file_text_truncated": int(len(data) > MAX_TEXT_BYTES),
    }


TEXT_ATTRS = (
    "experiment_file_text",
    "experiment_file_sha256",
    "experiment_file_bytes",
    "experiment_file_text_truncated",
)


def experiment_text_problem(attrs) -> str | None:
    """Why a result's stored experiment text does not match its stored sha256 and length, or None.

    A text cut at MAX_TEXT_BYTES is checked for its length only (the digest is of the whole file);
    a result without the text (a table, not a run) has nothing to check.
    """
    if "experiment_file_text" not in attrs:
        return None
    text = attrs["experiment_file_text"]
    digest, size = attrs.get("experiment_file_sha256"), attrs.get("experiment_file_bytes")
    if not isinstance(text, str) or not isinstance(digest, str):
        return "its experiment_file_text or experiment_file_sha256 attribute is missing or not text"
    data = text.encode("utf-8", errors="surrogatepass")
    if int(attrs.get("experiment_file_text_truncated", 0) or 0):
        if isinstance(size, (int, float)) and size > len(data) and len(data) <= MAX_TEXT_BYTES:
            return None
        return (
            f"its experiment_file_text is marked cut at {MAX_TEXT_BYTES} bytes but holds {len(data)} of "
            f"experiment_file_bytes = {size}"
        )
    actual = hashlib.sha256(data).hexdigest()
    if actual != digest:
        return (
            f"its experiment_file_text does not match its experiment_file_sha256 (stored {digest[:16]}..., "
            f"the text's {actual[:16]}...): the file was changed after it was written"
        )
    return None


@functools.lru_cache(maxsize=1)
def git_info() -> dict[str, str | int]:
    """The package repository's commit and whether tracked files differ from it ('' / -1 if unknown).

    Guarded: an installed copy has no repository, and git may be missing or slow
    (network file systems), so failures and timeouts give "unknown", never an error.
    """

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(
                ["git", "-C", str(PACKAGE_DIR), *args], capture_output=True, text=True, timeout=10, check=False
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if not commit:
        return {"git_commit": "", "git_dirty": -1}
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"git_commit": commit, "git_dirty": -1 if status is None else int(bool(status))}


def sweep_attrs(experiment, planned) -> dict:
    """Attributes that tie one run file to its experiment file and its place in the sweep."""
    attrs: dict = {
        "angio_sweep_version": __version__,
        **git_info(),
        "experiment_name": experiment.name,
        "experiment_file_path": str(Path(experiment.path).resolve()),
        **experiment_text_attrs(experiment.text),
        "run_id": planned.run_id,
        "sweep_dims": " ".join(planned.coords),
    }
    for dim, label in planned.coords.items():
        attrs[f"sweep_{dim}"] = label
    if getattr(experiment, "overrides", ()):  # --set on the command line: the file alone is not the configuration
        attrs["overrides"] = override_text(experiment.overrides)
    if getattr(experiment, "sweeps", ()):  # --sweep axes: each run's value is in its config and sweep_<dim>
        attrs["command_line_axes"] = "; ".join(axis.item for axis in experiment.sweeps)
    return attrs
