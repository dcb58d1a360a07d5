"""A run's files as one set, written all at once (README, "Reliability").

The protocol, for an output folder F:

1. Before anything is built, F is checked: a file in the way, a path below a file, a read-only place or
   a folder holding files that are not a result set is an `OutputError`, and nothing runs.
2. The run takes the lock `F.lock` beside F: created exclusively (a hard link of a complete file, so it
   is never seen empty), holding the PID. A second run into F is refused with a message naming the
   holder; a lock whose process is gone is taken over (under an flock, so two runs cannot both take it).
3. The whole set is written into a sibling temporary folder `.F.tmp-<token>` (file modes from the
   user's umask), each file flushed to disk.
4. The set is committed by renames: F to the sibling trash `.F.trash-<token>`, the temporary folder to
   F, then the trash is removed. A reader may briefly find no F, never a mixed one.
5. The lock is removed. Leftovers of a run that was killed outright (SIGKILL, power loss) are cleaned
   up by the next run into F, which holds the lock: a missing F is restored from them first.

The critical steps (taking and dropping the lock, the renames) run with SIGINT and SIGTERM deferred.
"""
from __future__ import annotations

import fcntl
import json
import os
import secrets
import shutil
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from cosim.shared.files import Writer, fsync_path, write_atomic
from cosim.shared.signals import deferred_signals

RUN_FILES = ("timeseries.parquet", "timeseries.csv", "summary.json", "head_path.png", "forces.png",
             "animation.mp4", "key_frames.png")   # the last two: cosim.views.animation, when a scenario asks for them
"""The files a co-simulation run may write; a folder holding anything else is never replaced."""


class OutputError(RuntimeError):
    """The output folder cannot take a run's results (named in the message); nothing was written."""


# -- the lock ----------------------------------------------------------------------------------------
def process_alive(pid: int) -> bool:
    """Whether process `pid` exists on this machine (a zombie counts as gone)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:   # exists, owned by another user
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _read_pid(path: Path) -> int | None:
    try:
        return int(path.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None


class _Lock:
    """`<folder>.lock`: exists exactly while a run writes into the folder; holds its PID and an flock."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.path = folder.with_name(folder.name + ".lock")
        self._fd: int | None = None

    def acquire(self) -> None:
        with deferred_signals():
            for _ in range(100):   # a few rounds at most: each lost race means another run made progress
                if self._try_create() or self._try_take_over():
                    return
            raise OutputError(f"cannot take the lock {self.path}: it keeps changing")

    def _try_create(self) -> bool:
        """Create the lock exclusively: a complete file (PID written, flock held) linked into place."""
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}-{secrets.token_hex(4)}")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.write(fd, f"{os.getpid()}\n".encode())
            os.fsync(fd)
            os.link(tmp, self.path)
        except FileExistsError:
            os.close(fd)
            return False
        except BaseException:
            os.close(fd)
            raise
        finally:
            tmp.unlink(missing_ok=True)
        self._fd = fd
        return True

    def _try_take_over(self) -> bool:
        """The lock exists: refuse if its holder lives, else take it over (True) or report a lost race."""
        try:
            fd = os.open(self.path, os.O_RDWR)
        except FileNotFoundError:
            return False   # released meanwhile: try to create it again
        try:
            pid = _read_pid(self.path)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:   # its holder (or another run taking it over) is alive
                raise self._held(pid) from None
            if pid is not None and pid != os.getpid() and process_alive(pid):
                raise self._held(pid)
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                return False
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            os.fsync(fd)
        except BaseException:
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
            raise
        self._fd = fd
        return True

    def _held(self, pid: int | None) -> OutputError:
        holder = f"process {pid}" if pid is not None else "another process"
        return OutputError(f"output folder {self.folder} is in use by another run ({holder} holds "
                           f"{self.path}); wait for it to finish, or choose another output folder")

    def release(self) -> None:
        with deferred_signals():
            if self._fd is not None:
                self.path.unlink(missing_ok=True)   # while the flock is held: no one can take it meanwhile
                os.close(self._fd)
                self._fd = None


# -- the folder -----------------------------------------------------------------------------------------
class ResultFolder:
    """One output folder that holds exactly one result set, replaced as a whole.

        with ResultFolder(path) as out:      # checks the folder and takes the lock
            out.commit({"summary.json": lambda p: p.write_text(...), ...})
    """

    def __init__(self, folder: Path, known_files: Iterable[str] = RUN_FILES) -> None:
        self.folder = Path(folder).absolute()
        self.known_files = frozenset(known_files)
        self._lock = _Lock(self.folder)
        self._token = f"{os.getpid()}-{secrets.token_hex(4)}"

    # sibling names of this run
    def _sibling(self, kind: str, token: str | None = None) -> Path:
        return self.folder.with_name(f".{self.folder.name}.{kind}-{token or self._token}")

    def check(self) -> None:
        """The pre-run check: the folder can be created or replaced by this user. Creates missing parents."""
        folder = self.folder
        for parent in reversed(folder.parents):
            if parent.exists() and not parent.is_dir():
                raise OutputError(f"output folder {folder} cannot be created: {parent} is a file, not a folder")
        if folder.exists() or folder.is_symlink():
            if folder.is_symlink() or not folder.is_dir():
                raise OutputError(f"output folder {folder} is in the way: it is a "
                                  f"{'symbolic link' if folder.is_symlink() else 'file'}, not a folder")
            foreign = sorted(p.name for p in folder.iterdir()
                             if p.name not in self.known_files or not p.is_file() or p.is_symlink())
            if foreign:
                raise OutputError(f"output folder {folder} holds {', '.join(foreign[:5])}"
                                  f"{' ...' if len(foreign) > 5 else ''}, which a run does not write: refusing to "
                                  f"replace it (results go into a folder of their own; choose another one)")
            if not os.access(folder, os.W_OK | os.X_OK):
                raise OutputError(f"output folder {folder} is read-only: its previous results cannot be replaced")
        try:
            folder.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"output folder {folder} cannot be created: {exc.strerror} ({exc.filename})") from None
        if not os.access(folder.parent, os.W_OK | os.X_OK):
            raise OutputError(f"output folder {folder} cannot be written: {folder.parent} is read-only")

    def __enter__(self) -> "ResultFolder":
        self.check()
        try:
            self._lock.acquire()
        except OSError as exc:
            raise OutputError(f"output folder {self.folder} cannot be written: cannot create the lock "
                              f"{self._lock.path}: {exc.strerror}") from None
        try:
            self._recover()
            self.check()   # again under the lock: another run may have changed it meanwhile
            self._probe()
        except BaseException:
            self._lock.release()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        with deferred_signals():
            shutil.rmtree(self._sibling("tmp"), ignore_errors=True)
            self._lock.release()

    def _leftovers(self) -> list[tuple[str, str, Path]]:
        prefix = f".{self.folder.name}."
        out = []
        for p in self.folder.parent.glob(f".{self.folder.name}.*-*"):
            kind, _, token = p.name[len(prefix):].partition("-")
            if kind in ("tmp", "trash") and token:
                out.append((kind, token, p))
        return out

    def _recover(self) -> None:
        """Under the lock: leftovers of a run killed outright. If it died between its two renames (F
        missing, its trash present), its new set, complete by then, is put in place; the rest goes."""
        with deferred_signals():
            trashes = [(token, path) for kind, token, path in self._leftovers() if kind == "trash"]
            if not self.folder.exists() and trashes:
                token, trash = trashes[0]
                new = self._sibling("tmp", token)
                os.rename(new if new.is_dir() else trash, self.folder)
            for _, _, path in self._leftovers():
                shutil.rmtree(path, ignore_errors=True)

    def _probe(self) -> None:
        """Create (and keep) this run's temporary folder now: a place that cannot take it fails before the run."""
        tmp = self._sibling("tmp")
        try:
            with deferred_signals():
                os.mkdir(tmp)   # mode 0o777 less the umask, like any folder the user creates
        except OSError as exc:
            raise OutputError(f"output folder {self.folder} cannot be written: {exc.strerror} ({tmp})") from None

    def commit(self, files: Mapping[str, Writer],
               folder_writers: Iterable[Callable[[Path], list[Path]]] = ()) -> list[Path]:
        """Write `files` (name -> writer(path)) into the temporary folder, then put the set in place.

        `folder_writers` write files of their own into the folder they are given (before the last of
        `files`, so that summary.json, given last, is written last) and return their paths.

        If a writer fails or the run is interrupted while writing, the temporary folder is removed and
        the folder keeps its previous set; the exception propagates.
        """
        unknown = set(files) - self.known_files
        assert not unknown, f"not a result file: {sorted(unknown)}"
        tmp = self._sibling("tmp")
        try:
            if not tmp.is_dir():
                with deferred_signals():
                    os.mkdir(tmp)
            *first, last = files
            extra = []
            for name in first:
                files[name](tmp / name)
            for write_into in folder_writers:
                extra += [Path(p).name for p in write_into(tmp)]
            assert set(extra) <= self.known_files, f"not a result file: {extra}"
            files[last](tmp / last)
            names = [*first, *extra, last]
            for name in names:
                fsync_path(tmp / name)
            fsync_path(tmp, directory=True)
            with deferred_signals():
                trash = self._sibling("trash")
                if self.folder.exists():
                    os.rename(self.folder, trash)
                os.rename(tmp, self.folder)
                fsync_path(self.folder.parent, directory=True)
                shutil.rmtree(trash, ignore_errors=True)
        except BaseException:
            with deferred_signals():
                shutil.rmtree(tmp, ignore_errors=True)
                if not self.folder.exists() and self._sibling("trash").exists():
                    os.rename(self._sibling("trash"), self.folder)   # failed between the renames: undo
            raise
        return [self.folder / name for name in names]


# -- writers ------------------------------------------------------------------------------------------
def json_writer(data: Mapping[str, Any]) -> Writer:
    text = json.dumps(data, indent=2, allow_nan=False) + "\n"   # serialised now: an error fails before writing
    return lambda path: path.write_text(text, encoding="utf-8")


def parquet_writer(df: pd.DataFrame, metadata: Mapping[str, str] | None = None) -> Writer:
    """Parquet with `metadata` (e.g. the run id) in the file's key-value metadata."""
    def write(path: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq
        table = pa.Table.from_pandas(df, preserve_index=False)
        extra = {k.encode(): v.encode() for k, v in (metadata or {}).items()}
        if df.attrs:   # as pandas' own to_parquet keeps them (read back by pandas.read_parquet)
            extra[b"PANDAS_ATTRS"] = json.dumps(df.attrs).encode()
        pq.write_table(table.replace_schema_metadata({**(table.schema.metadata or {}), **extra}), path)
    return write


def csv_writer(df: pd.DataFrame) -> Writer:
    return lambda path: df.to_csv(path, index=False, float_format="%.9g")


def figure_writer(make_figure: Callable[[], Any]) -> Writer:
    """A matplotlib figure as PNG, drawn when written (and closed afterwards)."""
    def write(path: Path) -> None:
        import matplotlib.pyplot as plt
        fig = make_figure()
        try:
            fig.savefig(path, format="png", dpi=120, bbox_inches="tight")
        finally:
            plt.close(fig)
    return write


def table_files(stem: str, df: pd.DataFrame, metadata: Mapping[str, str] | None = None) -> dict[str, Writer]:
    """A table as Parquet and CSV."""
    return {f"{stem}.parquet": parquet_writer(df, metadata), f"{stem}.csv": csv_writer(df)}


# -- single files outside a result set (validation summaries): write_atomic (cosim.shared.files) -------------
def write_json(path: Path, data: dict[str, Any]) -> Path:
    return write_atomic(path, json_writer(data))


def write_figure(path: Path, fig: Any) -> Path:
    """A matplotlib figure as PNG (closed afterwards)."""
    return write_atomic(path, figure_writer(lambda: fig))


def write_table(folder: Path, stem: str, df: pd.DataFrame) -> list[Path]:
    """The table as Parquet and CSV, each file atomic (not as one set: see ResultFolder for that)."""
    return [write_atomic(folder / name, writer) for name, writer in table_files(stem, df).items()]
