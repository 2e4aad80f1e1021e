"""One run of a sweep, as a Dask task on a worker: the scenario comes as text (the
worker needs the package, not the sweep's files); an exception of the run is returned
as the run's error, so that the sweep records it and goes on."""

import os
import socket
import time

from pydrake.common.yaml import yaml_load_typed

from dreamer_drake.hardware.realtime import limit_blas_threads
from dreamer_drake.scenario.run import run
from dreamer_drake.scenario.scenario import Scenario

_BLAS_LIMITED = False


def _one_blas_thread():
    # Once per worker process (a restarted worker is a new process): OpenBLAS's thread
    # pool slows these small matrices several times over and starves the other workers.
    global _BLAS_LIMITED
    if not _BLAS_LIMITED:
        limit_blas_threads(1)
        _BLAS_LIMITED = True


def worker_name() -> str:
    return f"{socket.gethostname()}/{os.getpid()}"


def run_task(run_id: str, scenario_yaml: str) -> dict:
    """Runs the scenario; returns {id, status 'ok' | 'error', metrics, error, run_wall_s,
    worker}. Never raises for a failing run (a worker that dies is Dask's to retry)."""
    _one_blas_thread()
    t0 = time.perf_counter()
    out = {"id": run_id, "worker": worker_name(), "metrics": {}, "error": None}
    try:
        scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
        scenario.Validate()
        out["metrics"] = run(scenario=scenario, progress=False).metrics
        out["status"] = "ok"
    except Exception as e:  # a run that raises is a result: recorded, the sweep goes on
        out["status"] = "error"
        out["error"] = f"{type(e).__name__}: {' '.join(str(e).split())}"
    out["run_wall_s"] = round(time.perf_counter() - t0, 3)
    return out
