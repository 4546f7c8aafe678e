"""What a sweep prints while it runs: one line per finished run with counts and an ETA, and progress of long runs."""

from __future__ import annotations

import math
import threading
import time


def format_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 10:
        return f"{seconds:.2g}s"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s" if m else f"{s}s"



class Progress:
    """Lines on a stream: one per finished run with done / failed / remaining and an ETA; per-run
    progress of long runs every ``every`` seconds."""

    def __init__(self, stream, total: int, every: float = 10.0, quiet: bool = False):
        self.stream = stream
        self.total = total
        self.every = every
        self.quiet = quiet
        self.done = self.failed = 0
        self.computed = 0
        self.t0 = time.monotonic()
        self.running: dict[str, tuple[str, float]] = {}
        self._last_progress: dict[str, float] = {}
        self._lock = threading.Lock()

    def print(self, text: str) -> None:
        if self.quiet:
            return
        with self._lock:
            print(text, file=self.stream, flush=True)

    def counted(self, outcome: RunOutcome) -> None:
        """A kept or finished run: counts only."""
        if outcome.status == "completed":
            self.done += 1
        else:
            self.failed += 1

    def eta(self, remaining: int, slots: int) -> float:
        if not self.computed:
            return math.nan
        elapsed = time.monotonic() - self.t0
        return elapsed / self.computed * remaining

    def started(self, rid: str, label: str) -> None:
        self.running[rid] = (label, time.monotonic())

    def finished(self, outcome: RunOutcome, slots: int) -> None:
        self.running.pop(outcome.run_id, None)
        self.counted(outcome)
        if not outcome.by_other:
            self.computed += 1
        remaining = self.total - self.done - self.failed
        n = self.done + self.failed
        width = len(str(self.total))
        line = (f"[{n:>{width}}/{self.total}] {outcome.status:<9} {outcome.wall_time:8.2f} s  {outcome.run_id}  "
                f"{outcome.label or '-'}  | done {self.done}, failed {self.failed}, remaining {remaining}, "
                f"ETA {format_duration(self.eta(remaining, slots)) if remaining else '0s'}")
        if outcome.by_other:
            line += "  (computed by another runner)"
        if outcome.failure_reason:
            line += "  (" + " ".join(outcome.failure_reason.split()) + ")"
        self.print(line)

    def run_progress(self, rid: str, step: int, n: int) -> None:
        """A running run's step: printed if it has run for ``every`` s since its last line."""
        now = time.monotonic()
        label, since = self.running.get(rid, ("", now))
        if now - self._last_progress.get(rid, since) < self.every:
            return
        self._last_progress[rid] = now
        self.print(f"      running  {rid}  {label or '-'}  step {step}/{n} ({100 * step / max(n, 1):.0f}%), "
                   f"{format_duration(now - since)} so far")

