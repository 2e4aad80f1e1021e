"""OUT/runs.csv: one row per finished run, appended and flushed as each run finishes, so
that an interrupted sweep leaves every finished run on disk and --resume skips them.

Columns: id, status (ok / error), pass, the parameters (by key), every metric of
RESULT_METRICS, push_responses, error (the message), run_wall_s (the task's wall time,
building included), worker (host/pid). Cells hold JSON (true, 0.25, [1, 2]); empty is
None; id, status, error and worker are plain text.
"""

import csv
import io
import json
import os
from pathlib import Path

from dreamer_drake.sweep.spec import RESULT_METRICS, SweepError

STATUSES = ("ok", "error")
TEXT_COLUMNS = ("id", "status", "error", "worker")


def header_for(sweep) -> list:
    return (["id", "status", "pass"] + [p.key for p in sweep.parameters]
            + list(RESULT_METRICS) + ["push_responses", "error", "run_wall_s", "worker"])


def _cell(column, value) -> str:
    if value is None:
        return ""
    if column in TEXT_COLUMNS:
        return " ".join(str(value).split())  # one line
    return json.dumps(value)


def _parse(column, text):
    if column in TEXT_COLUMNS:
        return text
    if text == "":
        return None
    try:
        return json.loads(text)
    except ValueError:
        return text


class RunsFile:
    """runs.csv of one output directory. Opening it for a fresh sweep refuses a file
    with rows (resume=False); for resume it keeps the finished rows and drops a last
    line cut short (a crash mid-write)."""

    def __init__(self, path, header: list, *, resume: bool):
        self.path = Path(path)
        self.header = list(header)
        self.rows = {}  # id -> parsed row, the finished runs
        self.skipped_lines = 0
        if self.path.exists() and self.path.stat().st_size > 0:
            if not resume:
                raise SweepError(f"{self.path}: exists with runs; use --resume to go on, or "
                                 "another --out")
            self._read()
        else:
            with open(self.path, "w", newline="") as f:
                f.write(self._line(self.header))
        self._file = open(self.path, "a", newline="")

    def _line(self, cells) -> str:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(cells)
        return buf.getvalue()

    def _read(self):
        data = self.path.read_bytes()
        if not data.endswith(b"\n"):  # a row cut short: drop it, it is run again
            data = data[:data.rfind(b"\n") + 1]
            with open(self.path, "wb") as f:
                f.write(data)
            self.skipped_lines += 1
        reader = csv.reader(io.StringIO(data.decode()))
        header = next(reader, None)
        if header != self.header:
            raise SweepError(f"{self.path}: its columns are not this sweep's (another sweep "
                             f"file wrote it); use another --out")
        for cells in reader:
            if len(cells) != len(self.header) or cells[1] not in STATUSES:
                self.skipped_lines += 1
                continue
            row = {c: _parse(c, t) for c, t in zip(self.header, cells)}
            self.rows.setdefault(row["id"], row)

    def __contains__(self, run_id) -> bool:
        return run_id in self.rows

    def append(self, row: dict) -> bool:
        """Writes the row (flushed to disk) unless its id is already in the file; returns
        whether it was written."""
        if row["id"] in self.rows:
            return False
        self._file.write(self._line([_cell(c, row.get(c)) for c in self.header]))
        self._file.flush()
        os.fsync(self._file.fileno())
        self.rows[row["id"]] = {c: row.get(c) for c in self.header}
        return True

    def close(self):
        self._file.close()


def read_rows(path) -> list:
    """The rows of a runs.csv, parsed (for reports and tests)."""
    with open(path, newline="") as f:
        reader = csv.reader(f)
        header = next(reader)
        return [{c: _parse(c, t) for c, t in zip(header, cells)} for cells in reader
                if len(cells) == len(header)]
