"""Output paths of the CLIs checked before any work, so that a bad one fails at once and not after a search."""

from __future__ import annotations

import os
from pathlib import Path


def output_path_problem(path: str | os.PathLike, *, directory: bool) -> str | None:
    """Why ``path`` cannot be written as a directory (``directory``) or a file, checked before any work:
    the wrong kind already there, or its nearest existing ancestor not a writable directory; else None."""
    path = Path(path)
    if path.exists():
        if directory and not path.is_dir():
            return "is a file, not a directory"
        if not directory and path.is_dir():
            return "is a directory, not a file"
    probe = path if directory and path.exists() else path.parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        return f"{probe} is not writable"
    return None
