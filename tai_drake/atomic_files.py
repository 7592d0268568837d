"""Writing result files so that a reader (or a crash) never sees half a file: temp file, fsync, rename."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """``text`` into ``path`` via a temporary file in the same directory and ``os.replace`` (mode 0644)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | os.PathLike, doc: Any, *, indent: int | None = None,
                      allow_nan: bool = False, compact: bool = False) -> Path:
    """JSON of ``doc`` written atomically; ``compact`` drops the spaces after separators."""
    separators = (",", ":") if compact else None
    text = json.dumps(doc, indent=indent, separators=separators, allow_nan=allow_nan)
    return write_text_atomic(path, text + "\n" if compact else text)
