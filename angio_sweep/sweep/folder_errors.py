"""Errors about a results folder's own files, light to import (the command line catches them: exit 2).

``FolderFileError`` is the base: a file of the folder that is damaged (``CorruptFileError``) or a path
that leaves the folder (``OutsideFolderError``). Each message names the file.
"""

from __future__ import annotations

from pathlib import Path


class FolderFileError(ValueError):
    """A file of a results folder that cannot be trusted: the message names it and says what to do."""


class CorruptFileError(FolderFileError):
    """A file of a results folder that cannot be read or does not match its digest: the message names it."""

    def __init__(self, path, reason: str, remedy: str = ""):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{self.path}: {reason}" + (f"; {remedy}" if remedy else ""))


class OutsideFolderError(FolderFileError):
    """A path of a results folder that leaves it (``..``, an absolute name) or goes through a symbolic link."""


class CorruptRunWarning(UserWarning):
    """A damaged file of a results folder left out (a run read as missing, a table rebuilt): the file named.
    The command line prints it as one ``warning:`` line."""
