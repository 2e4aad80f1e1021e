"""Runs a sweep's runs on Dask distributed: each run one task, the results written to
OUT/runs.csv as they finish (dask.distributed.as_completed), the reports at the end.

Nothing lost, nothing twice: a run's id is the hash of its parameters; runs.csv is
appended and flushed per run; --resume skips the ids already in it (ok or error); a
task whose worker dies is given to another worker by Dask (up to allowed_failures
deaths, then recorded as an error); a result whose id is already written is dropped;
Ctrl-C cancels what is still running and leaves runs.csv whole.
"""

from dataclasses import dataclass
import json
import logging
import os
from pathlib import Path
import sys
import time

import dask
from dask.distributed import Client, LocalCluster, as_completed

from dreamer_drake.sweep.report import format_table, write_reports
from dreamer_drake.sweep.runs import RunsFile, header_for, read_rows
from dreamer_drake.sweep.spec import RESULT_METRICS, SweepError
from dreamer_drake.sweep.task import run_task

ALLOWED_FAILURES = 3  # worker deaths a run may cause before it is recorded as an error


@dataclass
class Outcome:
    planned: int  # the sweep's runs
    done_before: int  # finished before this call (--resume)
    submitted: int
    written: int  # rows this call wrote
    duplicates_dropped: int
    interrupted: bool
    summary: dict


class Progress:
    """done / total, passes, failures, errors, ETA: one redrawn line on a terminal, one
    line per finished run otherwise."""

    def __init__(self, total, done, stream=None):
        self.total, self.done = total, done
        self.passed = self.failed = self.errors = 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0, self.new = time.perf_counter(), 0

    def update(self, row):
        self.done += 1
        self.new += 1
        if row["status"] == "error":
            self.errors += 1
        elif row["pass"]:
            self.passed += 1
        else:
            self.failed += 1
        elapsed = time.perf_counter() - self.t0
        left = self.total - self.done
        eta = elapsed / self.new * left
        eta_text = f"{int(eta // 3600)}:{int(eta % 3600 // 60):02d}:{int(eta % 60):02d}"
        counts = (f"{self.done}/{self.total}  pass {self.passed}  fail {self.failed}  "
                  f"error {self.errors}  ETA {eta_text}")
        if self.tty:
            bar = int(30 * self.done / max(self.total, 1))
            self.stream.write(f"\r[{'#' * bar}{'.' * (30 - bar)}] {counts}")
            if left == 0:
                self.stream.write("\n")
        else:
            state = row["status"] if row["status"] == "error" else (
                "pass" if row["pass"] else "fail")
            self.stream.write(f"[{counts}] run {row['id']} {state} "
                              f"({row['run_wall_s']:.1f} s on {row['worker']})\n")
        self.stream.flush()

    def close(self):
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _row(sweep, run, result) -> dict:
    metrics = result.get("metrics") or {}
    row = {"id": run.id, "status": result["status"], "error": result.get("error"),
           "run_wall_s": result.get("run_wall_s"), "worker": result.get("worker")}
    row.update(run.params)
    for m in RESULT_METRICS:
        row[m] = metrics.get(m)
    row["push_responses"] = metrics.get("push_responses")
    row["pass"] = sweep.rule({m: row[m] for m in RESULT_METRICS}) \
        if row["status"] == "ok" else None
    return row


def _check_out_dir(sweep, out: Path, resume: bool) -> None:
    meta_path = out / "sweep.json"
    meta = {"sweep": sweep.name, "file": str(sweep.path), "fingerprint": sweep.fingerprint,
            "runs": len(sweep.runs)}
    if meta_path.exists() and resume:
        old = json.loads(meta_path.read_text())
        if old.get("fingerprint") != sweep.fingerprint:
            raise SweepError(f"{out}: written by another sweep (its base scenario, set, "
                             f"parameters, derived, samples or seed differ: fingerprint "
                             f"{old.get('fingerprint')}, this file's {sweep.fingerprint}); "
                             "use another --out")
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")


def local_cluster(workers: int, allowed_failures: int = ALLOWED_FAILURES):
    """A LocalCluster of `workers` processes, one thread each (and one BLAS thread:
    Dask's worker environment sets OMP/OPENBLAS/MKL_NUM_THREADS=1, task.py the rest)."""
    dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures})
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR)


def run_sweep(sweep, out, *, client=None, workers: int = 2, scheduler: str | None = None,
              resume: bool = False, max_runs: int | None = None, stream=None,
              allowed_failures: int = ALLOWED_FAILURES) -> Outcome:
    """Runs the sweep's runs not yet in OUT/runs.csv (all of them, or the first
    max_runs), on `client`, else on the cluster at `scheduler`, else on a LocalCluster
    of `workers` processes; then writes OUT/summary.json and OUT/envelope.png."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _check_out_dir(sweep, out, resume)
    runs_file = RunsFile(out / "runs.csv", header_for(sweep), resume=resume)
    done_before = sum(1 for r in sweep.runs if r.id in runs_file)
    pending = [r for r in sweep.runs if r.id not in runs_file]
    if max_runs is not None:
        pending = pending[:max_runs]
    stream = stream or sys.stderr
    progress = Progress(done_before + len(pending), done_before, stream)
    written = dropped = 0
    interrupted = False
    cluster = own_client = None
    futures = {}
    try:
        if pending:
            if client is None:
                if scheduler:
                    own_client = Client(scheduler)
                else:
                    cluster = local_cluster(workers, allowed_failures)
                    own_client = Client(cluster)
                client = own_client
            by_key = {}
            for run in pending:
                f = client.submit(run_task, run.id, run.scenario_yaml, key=f"run-{run.id}",
                                  pure=False)
                futures[f.key] = f
                by_key[f.key] = run
            for f in as_completed(list(futures.values())):
                run = by_key[f.key]
                try:
                    result = f.result()
                except Exception as e:  # KilledWorker: the run took its workers down
                    result = {"status": "error", "worker": None, "run_wall_s": None,
                              "error": f"{type(e).__name__}: {' '.join(str(e).split())}"}
                row = _row(sweep, run, result)
                if runs_file.append(row):
                    written += 1
                    progress.update(row)
                else:
                    dropped += 1
                futures.pop(f.key, None)
    except KeyboardInterrupt:
        interrupted = True
        stream.write(f"\ninterrupted: {len(runs_file.rows)} runs in {runs_file.path}; "
                     "--resume runs the others\n")
    finally:
        runs_file.close()
        if futures and client is not None:
            try:
                client.cancel(list(futures.values()))
            except Exception:  # the cluster may already be going down (Ctrl-C)
                pass
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()
        progress.close()
    rows = [r for r in read_rows(out / "runs.csv") if r["id"] in {x.id for x in sweep.runs}]
    summary = write_reports(sweep, rows, out)
    return Outcome(len(sweep.runs), done_before, len(pending), written, dropped,
                   interrupted, summary)


__all__ = ["run_sweep", "local_cluster", "Outcome", "format_table"]
