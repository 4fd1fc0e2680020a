"""CSV logs of a run, written with pandas: episodes.csv, updates.csv, eval.csv, events.csv."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

LOG_FILES = ("episodes", "updates", "eval", "events")


class RunLogger:
    """Buffers rows per table and appends them to ``<run_dir>/<table>.csv``.

    Rows are flushed every ``flush_every`` rows of a table and on ``flush()``; ``rows_written``
    tells how many rows each file holds, so a resumed run can continue without duplicates.
    """

    def __init__(self, run_dir: str | Path, flush_every: int = 200) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.flush_every = flush_every
        self._pending: dict[str, list[dict[str, Any]]] = {name: [] for name in LOG_FILES}
        self.rows_written: dict[str, int] = dict.fromkeys(LOG_FILES, 0)
        self._columns: dict[str, list[str]] = {}

    def path(self, table: str) -> Path:
        return self.run_dir / f"{table}.csv"

    def log(self, table: str, row: dict[str, Any]) -> None:
        """Queue one row for ``table`` (one of episodes, updates, eval, events)."""
        pending = self._pending[table]
        pending.append(row)
        if len(pending) >= self.flush_every:
            self._flush_table(table)

    def _flush_table(self, table: str) -> None:
        rows = self._pending[table]
        if not rows:
            return
        path = self.path(table)
        frame = pd.DataFrame(rows)
        header = self.rows_written[table] == 0 or not path.exists()
        if header:
            self._columns[table] = list(frame.columns)
        elif table not in self._columns:
            self._columns[table] = list(pd.read_csv(path, nrows=0).columns)
        # Later chunks keep the first chunk's columns, so appended rows stay aligned.
        frame = frame.reindex(columns=self._columns[table])
        frame.to_csv(path, mode="a", header=header, index=False)
        self.rows_written[table] += len(rows)
        rows.clear()

    def flush(self) -> None:
        """Write every queued row."""
        for table in LOG_FILES:
            self._flush_table(table)

    def state_dict(self) -> dict[str, Any]:
        """Rows on disk per table (call ``flush()`` first)."""
        return {"rows_written": dict(self.rows_written)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Cut each CSV back to the rows a checkpoint knew of, so no row is duplicated."""
        self.rows_written = dict.fromkeys(LOG_FILES, 0)
        self.rows_written.update({k: int(v) for k, v in state["rows_written"].items()})
        self._columns = {}
        for table, rows in self.rows_written.items():
            path = self.path(table)
            if rows == 0:
                path.unlink(missing_ok=True)
            elif path.exists():
                frame = pd.read_csv(path)
                frame.iloc[:rows].to_csv(path, index=False)
        self._pending = {name: [] for name in LOG_FILES}
