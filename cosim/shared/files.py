"""Files at the bottom of every layer: reading a table with an error that names the file, and writing one file
atomically. The run core, the studies, the views and the ratings all read and write through these, so none
of them needs another layer's module for it.

Reading (a run's time series, a crash-tool export, test curves): CSV or Parquet, with an error that names
the file instead of a traceback. Writing: under a temporary name beside the target, flushed to disk, then
renamed, with SIGINT and SIGTERM deferred across the rename (a reader finds the old file or the new one).
"""
from __future__ import annotations

import os
import secrets
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from cosim.shared.signals import deferred_signals

Writer = Callable[[Path], None]
"""Writes one file's content to the path it is given (a temporary name; the caller renames it)."""


def read_table(path: Path | str, what: str = "input") -> pd.DataFrame:
    """A CSV (one header row, comma-separated; lines starting with '#' are comments) or Parquet table."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} file {path.resolve()} not found")
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, comment="#")
    except Exception as exc:  # pandas and pyarrow raise many types for a malformed file
        raise ValueError(f"{what} file {path.resolve()} cannot be read as a table: {exc}") from None


def fsync_path(path: Path, directory: bool = False) -> None:
    """Flush a file's (or a folder's entries', `directory`) content to disk."""
    fd = os.open(path, os.O_RDONLY | (os.O_DIRECTORY if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path, writer: Writer) -> Path:
    """One file written under a temporary name beside `path`, then renamed (mode from the umask)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    try:
        writer(tmp)
        fsync_path(tmp)
        with deferred_signals():
            os.replace(tmp, path)
    finally:
        with deferred_signals():
            tmp.unlink(missing_ok=True)
    return path
