"""``ConfigError``, the error of every invalid input file or key, and the "did you mean" of its messages.

Standard library only, so that the command line can catch it without importing the schema.
"""

from __future__ import annotations

import difflib


class ConfigError(ValueError):
    """Invalid configuration. ``str(err)`` names the source, key path and expectation."""

    def __init__(self, problems: list[str], source: str | None = None):
        self.problems = problems
        self.source = source
        head = f"{source}: " if source else ""
        if len(problems) == 1:
            super().__init__(head + problems[0])
        else:
            super().__init__(head + f"{len(problems)} problems:\n" + "\n".join(f"  - {p}" for p in problems))


def did_you_mean(word, choices, fmt: str = "'{}'") -> str:
    """' (did you mean ...?)' for the closest of ``choices`` to ``word``, or ''."""
    hint = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.6)
    return f" (did you mean {fmt.format(hint[0])}?)" if hint else ""
