"""CSV logs of a run, written with pandas: episodes.csv, updates.csv, eval.csv, events.csv.

Run files are never written through symlinks (``check_no_links`` refuses a run directory
holding one; the CSVs are opened without following links). The resume's cut-back keeps the
first rows of each file byte for byte (no pandas round trip) in a temporary file that then
replaces the file, so a crash at any moment leaves either the old file or the new one.
"""

from __future__ import annotations

import csv
import errno
import io
import os
import stat
from pathlib import Path
from typing import Any, BinaryIO

import pandas as pd

from dqnlib.run.checkpoint import fsync_dir
from dqnlib.run.faults import fault

LOG_FILES = ("episodes", "updates", "eval", "events", "throughput")
_CHUNK = 1 << 20


class RunFilesError(ValueError):
    """A run's CSV files are not what the run expects: leftover, symlinked, or short."""


#: What a run writes in its directory besides the CSVs (the lock is opened without following
#: a link): none of them, nor ``checkpoints/``, may be a symlink (``check_no_links``).
RUN_FILES = ("config.json", "summary.json", "model.pt", "model_best.pt", "episodes.png")


def _symlink_error(path: Path, kind: str = "file") -> RunFilesError:
    return RunFilesError(
        f"{path} is a symlink: dqnlib never writes run files through links; "
        f"replace it with a regular {kind}"
    )


def check_no_links(run_dir: str | Path) -> None:
    """Refuse a run directory where a run file (``RUN_FILES``, the CSVs) or ``checkpoints/`` is
    a symlink, dangling or not: nothing of a run is written through a link.

    Args:
        run_dir: The run directory.

    Raises:
        RunFilesError: Naming the first link.
    """
    run_dir = Path(run_dir)
    for name in (*RUN_FILES, *(f"{table}.csv" for table in LOG_FILES)):
        if (run_dir / name).is_symlink():
            raise _symlink_error(run_dir / name)
    if (run_dir / "checkpoints").is_symlink():
        raise _symlink_error(run_dir / "checkpoints", "directory")


def _check_regular(path: Path) -> bool:
    """Whether ``path`` exists; a symlink or anything but a regular file is refused."""
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return False
    if stat.S_ISLNK(mode):
        raise _symlink_error(path)
    if not stat.S_ISREG(mode):
        raise RunFilesError(f"{path} is not a regular file")
    return True


def _open(path: Path, flags: int) -> int:
    """``os.open`` that never follows a symlink in the last component."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644)
    except OSError as err:
        if err.errno == errno.ELOOP:
            raise _symlink_error(path) from None
        raise


def _read_header(path: Path) -> list[str]:
    with open(_open(path, os.O_RDONLY), newline="", encoding="utf-8") as src:
        return next(csv.reader(src), [])


def _record_bytes(handle: BinaryIO, records: int) -> tuple[int, int]:
    """Bytes taken by the first ``records`` complete CSV records of ``handle``, and how many
    complete records were found (fewer when the file is short).

    A newline inside a quoted field does not end a record, and a last line without its
    newline is a partial record, never counted.
    """
    offset = found = quotes = position = 0
    for line in handle:
        position += len(line)
        quotes += line.count(b'"')
        if not line.endswith(b"\n"):
            break
        if quotes % 2 == 0:
            offset, found, quotes = position, found + 1, 0
            if found == records:
                break
    return offset, found


def _copy(src: BinaryIO, dst: BinaryIO, count: int, path: Path) -> None:
    while count > 0:
        chunk = src.read(min(count, _CHUNK))
        if not chunk:
            raise RunFilesError(f"{path} shrank while it was being cut back")
        dst.write(chunk)
        count -= len(chunk)


def _temporary(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp")


def _cut(path: Path, keep: int) -> None:
    """Replace ``path`` by its first ``keep`` bytes: a temporary file in the same directory,
    fsync, rename, fsync of the directory."""
    tmp = _temporary(path)
    try:
        with (
            open(_open(path, os.O_RDONLY), "rb") as src,
            open(_open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), "wb") as out,
        ):
            half = keep // 2
            _copy(src, out, half, path)
            out.flush()
            fault("run_log.truncate.mid")
            _copy(src, out, keep - half, path)
            out.flush()
            os.fsync(out.fileno())
        fault("run_log.truncate.rename")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def _replace(path: Path, data: bytes) -> None:
    """Put ``data`` at ``path`` whole: a temporary file, fsync, rename, as ``_cut`` does."""
    tmp = _temporary(path)
    try:
        with open(_open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), "wb") as out:
            out.write(data)
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)


def _widen(path: Path, columns: list[str]) -> None:
    """Rewrite ``path`` with the header ``columns`` (the old ones first), its rows blank in
    the new columns, through ``_replace``."""
    with open(_open(path, os.O_RDONLY), newline="", encoding="utf-8") as src:
        rows = list(csv.reader(src))
    width = len(columns)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(columns)
    writer.writerows(row + [""] * (width - len(row)) for row in rows[1:])
    _replace(path, text.getvalue().encode("utf-8"))


def check_fresh(run_dir: str | Path) -> None:
    """Refuse a directory that a new run is about to use when it already holds log CSVs.

    Args:
        run_dir: The directory.

    Raises:
        RunFilesError: If it holds any of the log CSVs (``LOG_FILES``).
    """
    run_dir = Path(run_dir)
    found = [f"{t}.csv" for t in LOG_FILES if os.path.lexists(run_dir / f"{t}.csv")]
    if found:
        raise RunFilesError(
            f"run directory {run_dir} already holds {', '.join(found)} from an earlier run: "
            f"move them away or choose another --run-dir"
        )


class RunLogger:
    """Buffers rows per table and appends them to ``<run_dir>/<table>.csv``.

    Rows are flushed every ``flush_every`` rows of a table and on ``flush()``; ``rows_written``
    tells how many rows each file holds, so a resumed run can continue without duplicates.
    A symlinked log file, or a non-empty one this run has written no row to, raises
    ``RunFilesError``.

    Args:
        run_dir: The run directory (created if missing).
        flush_every: Rows of a table queued before they are written.

    Raises:
        RunFilesError: If ``run_dir`` is not a directory or a log file is a symlink or not a regular
            file.
    """

    def __init__(self, run_dir: str | Path, flush_every: int = 200) -> None:
        self.run_dir = Path(run_dir)
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise RunFilesError(f"run directory {self.run_dir} is not a directory") from None
        for table in LOG_FILES:
            _check_regular(self.path(table))
        self.flush_every = flush_every
        self._pending: dict[str, list[dict[str, Any]]] = {name: [] for name in LOG_FILES}
        self.rows_written: dict[str, int] = dict.fromkeys(LOG_FILES, 0)
        self._columns: dict[str, list[str]] = {}

    def path(self, table: str) -> Path:
        """The CSV file of ``table``.

        Args:
            table: One of ``LOG_FILES``.
        """
        return self.run_dir / f"{table}.csv"

    def log(self, table: str, row: dict[str, Any]) -> None:
        """Queue one row for ``table`` (one of ``LOG_FILES``).

        Args:
            table: One of ``LOG_FILES``.
            row: Column name -> value.

        Raises:
            RunFilesError: If the flush it may trigger finds the file holding rows this run did not
                write.
        """
        pending = self._pending[table]
        pending.append(row)
        if len(pending) >= self.flush_every:
            self._flush_table(table)

    def _flush_table(self, table: str) -> None:
        rows = self._pending[table]
        if not rows:
            return
        path = self.path(table)
        _check_regular(path)
        try:
            fd: int | None = _open(path, os.O_WRONLY | os.O_APPEND)
        except FileNotFoundError:
            fd = None
        try:
            size = 0 if fd is None else os.fstat(fd).st_size
            if self.rows_written[table] == 0 and size > 0:
                raise RunFilesError(
                    f"{path} already holds rows that this run did not write (left from an "
                    f"earlier run?): move it away or choose another --run-dir"
                )
            frame = pd.DataFrame(rows)
            if size == 0:
                self._columns[table] = list(frame.columns)
            else:
                if table not in self._columns:
                    self._columns[table] = _read_header(path)
                new = [name for name in frame.columns if name not in self._columns[table]]
                if new:  # a column first seen now: the file's header and rows widen to hold it
                    os.close(fd)
                    fd = None
                    self._columns[table] += new
                    _widen(path, self._columns[table])
                    fd = _open(path, os.O_WRONLY | os.O_APPEND)
            # Every chunk is written in the file's columns, so appended rows stay aligned.
            frame = frame.reindex(columns=self._columns[table])
            data = memoryview(frame.to_csv(header=size == 0, index=False).encode("utf-8"))
            if size == 0:  # a reader never sees the file without its header
                _replace(path, bytes(data))
            else:
                while data:  # one write call for a chunk of any usual size
                    data = data[os.write(fd, data) :]
        finally:
            if fd is not None:
                os.close(fd)
        self.rows_written[table] += len(rows)
        rows.clear()

    def flush(self) -> None:
        """Write every queued row."""
        for table in LOG_FILES:
            self._flush_table(table)

    def fsync(self) -> None:
        """Write every queued row and force every log file with rows onto the disk.

        Call it before a checkpoint takes ``state_dict()``, so that a checkpoint never counts
        rows that are not on disk.
        """
        self.flush()
        for table in LOG_FILES:
            if self.rows_written[table] == 0:
                continue
            path = self.path(table)
            try:
                fd = _open(path, os.O_RDONLY)
            except FileNotFoundError:
                raise RunFilesError(
                    f"{path} is missing although {self.rows_written[table]} rows were written to it"
                ) from None
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fsync_dir(self.run_dir)

    def state_dict(self) -> dict[str, Any]:
        """Rows on disk per table (call ``flush()`` or ``fsync()`` first)."""
        return {"rows_written": dict(self.rows_written)}

    def _kept_bytes(self, table: str, rows: int) -> int:
        """Bytes of the header and first ``rows`` rows of ``table``'s file."""
        path = self.path(table)
        exists = _check_regular(path)
        if rows == 0:
            return 0
        if not exists:
            raise RunFilesError(f"{path} is missing, but the checkpoint counts {rows} rows in it")
        with open(_open(path, os.O_RDONLY), "rb") as src:
            offset, found = _record_bytes(src, rows + 1)
        if found < rows + 1:
            raise RunFilesError(
                f"{path} holds {max(found - 1, 0)} complete rows, but the checkpoint counts "
                f"{rows}: the log was cut or edited after the checkpoint"
            )
        return offset

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Cut each CSV back to the rows a checkpoint knew of, so no row is duplicated.

        Every file is checked before any is changed; the kept rows stay byte-identical.

        Args:
            state: What ``state_dict()`` returned (in a checkpoint).

        Raises:
            RunFilesError: If a file is missing or holds fewer rows than the checkpoint counts.
        """
        saved = state["rows_written"]
        rows = {table: int(saved.get(table, 0)) for table in LOG_FILES}
        keep = {table: self._kept_bytes(table, count) for table, count in rows.items()}
        for table, size in keep.items():
            path = self.path(table)
            _temporary(path).unlink(missing_ok=True)  # left by a cut-back that was killed
            if size == 0:
                if path.exists():
                    path.unlink()
                    fsync_dir(self.run_dir)
            elif size < path.stat().st_size:
                _cut(path, size)
        self.rows_written = rows
        self._columns = {}
        self._pending = {name: [] for name in LOG_FILES}
