"""`dreamer-drake sweep`: the sweep file (grid, samples, derived values, the pass rule
and its one-line errors), runs.csv (ids, resume, a row cut short) and, on a local Dask
cluster of two worker processes, the smoke sweep end to end, a run that raises, a
worker killed during a run and an interrupted sweep resumed."""

import csv
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest

from dreamer_drake.sweep.expressions import Expression, ExpressionError
from dreamer_drake.sweep.report import wilson
from dreamer_drake.sweep.runs import RunsFile, header_for, read_rows
from dreamer_drake.sweep.spec import RESULT_METRICS, SweepError, load_sweep, run_id

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "diagrams" / "sweeps" / "smoke.yaml"
BASE = ROOT / "diagrams" / "balance_push.yaml"


def write(tmp_path, text, name="sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text.replace("BASE", str(BASE)))
    return path


# --- the expression language -------------------------------------------------------

def test_pass_rule_evaluates_names_numbers_comparisons_and_or_not():
    rule = Expression("not fell and com_error_max_m < 0.05", kind="rule",
                      names=RESULT_METRICS, where="pass")
    assert rule({"fell": False, "com_error_max_m": 0.01}) is True
    assert rule({"fell": True, "com_error_max_m": 0.01}) is False
    assert rule({"fell": False, "com_error_max_m": 0.06}) is False
    # A metric that does not apply (None) fails a comparison instead of raising.
    assert rule({"fell": False, "com_error_max_m": None}) is False
    chained = Expression("0.1 <= distance_climbed_m < 2 or -1 > tilt_max_deg", kind="rule",
                         names=RESULT_METRICS, where="pass")
    assert chained({"distance_climbed_m": 0.5, "tilt_max_deg": 3}) is True
    assert chained({"distance_climbed_m": 2.5, "tilt_max_deg": 3}) is False


@pytest.mark.parametrize("text, message", [
    ("__import__('os').system('true')", "is not allowed"),
    ("fell.__class__", "is not allowed"),
    ("com_error_max_m + 1 < 2", "is not allowed"),
    ("[fell]", "is not allowed"),
    ("'text' == fell", "only numbers"),
    ("fell is True", "comparisons are"),
    ("not fell and", "is not an expression"),
    ("not fel", "unknown metric 'fel'"),
])
def test_pass_rule_rejects_everything_else_in_one_line(text, message):
    with pytest.raises(ExpressionError) as e:
        Expression(text, kind="rule", names=RESULT_METRICS, where="pass", noun="metric")
    assert message in str(e.value) and "\n" not in str(e.value)
    assert str(e.value).startswith("pass: ")


def test_derived_value_arithmetic_lists_and_functions():
    e = Expression("[f * cos(radians(a)), f * sin(radians(a)), 0]", kind="value",
                   names=["f", "a"], where="derived.x")
    assert e({"f": 100.0, "a": 90.0}) == pytest.approx([0.0, 100.0, 0])
    with pytest.raises(ExpressionError, match="not allowed"):
        Expression("open('x')", kind="value", names=[], where="derived.x")
    with pytest.raises(ExpressionError, match="failed for"):
        Expression("1 / f", kind="value", names=["f"], where="derived.x")({"f": 0.0})


def test_wilson_interval():
    assert wilson(0, 0) == (None, None)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = wilson(10, 10)
    assert hi == pytest.approx(1.0) and lo == pytest.approx(0.7225, abs=1e-4)


# --- the sweep file ------------------------------------------------------------------

def test_smoke_sweep_file_is_four_runs_of_at_most_one_second():
    s = load_sweep(SMOKE)
    assert len(s.runs) == 4 and len({r.id for r in s.runs}) == 4
    assert s.duration <= 1.0
    assert all("duration=1.0" in r.overrides for r in s.runs)
    # The derived push force reached each run's scenario.
    forces = sorted(r.scenario_yaml.count("force: [40.0, 0.0, 0.0]") for r in s.runs)
    assert forces == [0, 0, 1, 1]


def test_grid_times_samples_seeded_and_ids_from_the_parameters(tmp_path):
    text = """
base: BASE
parameters:
  terrain.friction: {values: [0.6, 1.0]}
  model_error.mass: {uniform: [-0.05, 0.05]}
  sensors.seed: {choice: [0, 1, 2, 3]}
samples: 3
seed: 7
pass: not fell
"""
    a, b = load_sweep(write(tmp_path, text)), load_sweep(write(tmp_path, text, "b.yaml"))
    assert len(a.runs) == 6
    assert [r.id for r in a.runs] == [r.id for r in b.runs]  # the seed fixes the draws
    for r in a.runs:
        assert r.id == run_id(dict(reversed(list(r.params.items()))))  # order-free
        assert -0.05 <= r.params["model_error.mass"] <= 0.05
    c = load_sweep(write(tmp_path, text.replace("seed: 7", "seed: 8"), "c.yaml"))
    assert {r.id for r in c.runs} != {r.id for r in a.runs}


BAD_SWEEPS = [
    ("base: BASE\npass: not fell\nparameter: {}\n", "parameter: unknown field"),
    ("parameters: {}\npass: not fell\n", "base: missing"),
    ("base: nowhere.yaml\npass: not fell\n", "base: scenario file not found"),
    ("base: BASE\n", "pass: missing"),
    ("base: BASE\npass: not fell and com_error < 0.05\n",
     "pass: unknown metric 'com_error' in"),
    ("base: BASE\npass: not fell\nparameters:\n  terrain.slope_deg: {range: [0, 1]}\n",
     "parameters.terrain.slope_deg: expected one of"),
    ("base: BASE\npass: not fell\nparameters:\n  terrain.friction: {uniform: [1, 0.5]}\n",
     "parameters.terrain.friction.uniform: expected [lo, hi] with lo < hi"),
    ("base: BASE\npass: not fell\nparameters:\n  terrain.frction: {values: [0.5]}\n",
     "parameters.terrain.frction: --set: scenario.terrain.frction: unknown field"),
    ("base: BASE\npass: not fell\nparameters:\n  terrain.slope_deg: {values: [5, 25]}\n",
     "run terrain.slope_deg=25: scenario.terrain.slope_deg: 25.0 is out of range"),
    ("base: BASE\npass: not fell\nparameters:\n  push: {values: [1]}\n",
     "parameters.push: neither a scenario field"),
    ("base: BASE\npass: not fell\nparameters:\n  f: {values: [1]}\nderived:\n"
     "  disturbances.pushes[0].force: '[g, 0, 0]'\n", "derived.disturbances.pushes[0].force: "
     "unknown parameter 'g'"),
    ("base: BASE\npass: not fell\nsamples: 4\nparameters:\n  sensors.seed: {values: [1]}\n",
     "samples: 4 draws need a random parameter"),
    ("base: BASE\npass: not fell\nduration: -1\n", "duration: must be a number > 0"),
    ("base: BASE\npass: not fell\nreport: {metric: speed}\n", "report.metric: unknown metric"),
    ("base: BASE\npass: [not fell\n", "not YAML"),
]


@pytest.mark.parametrize("text, message", BAD_SWEEPS)
def test_bad_sweep_file_is_a_one_line_error_naming_file_and_field(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(SweepError) as e:
        load_sweep(path)
    assert str(e.value).startswith(f"{path}: "), e.value
    assert message in str(e.value) and "\n" not in str(e.value), e.value


def test_bad_sweep_file_on_the_command_line_exits_2_before_any_run(tmp_path):
    path = write(tmp_path, "base: BASE\npass: not fell and com_eror_max_m < 0.05\n")
    p = subprocess.run([sys.executable, "-m", "dreamer_drake.cli", "sweep", str(path),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    assert "unknown metric 'com_eror_max_m'" in p.stderr and "com_error_max_m" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


# --- runs.csv --------------------------------------------------------------------------

def test_runs_file_refuses_a_fresh_sweep_over_rows_and_repairs_a_row_cut_short(tmp_path):
    sweep = load_sweep(SMOKE)
    header = header_for(sweep)
    f = RunsFile(tmp_path / "runs.csv", header, resume=False)
    ids = [r.id for r in sweep.runs]
    assert f.append({"id": ids[0], "status": "ok", "pass": True, "fell": False})
    assert not f.append({"id": ids[0], "status": "ok", "pass": True})  # never twice
    assert f.append({"id": ids[1], "status": "error", "error": "RuntimeError: x\ny"})
    f.close()
    with open(tmp_path / "runs.csv", "a") as g:
        g.write(f"{ids[2]},ok,tr")  # a crash in the middle of a row
    with pytest.raises(SweepError, match="use --resume"):
        RunsFile(tmp_path / "runs.csv", header, resume=False)
    again = RunsFile(tmp_path / "runs.csv", header, resume=True)
    assert set(again.rows) == set(ids[:2]) and again.skipped_lines == 1
    assert again.rows[ids[1]]["error"] == "RuntimeError: x y"
    again.close()
    assert (tmp_path / "runs.csv").read_text().endswith("\n")
    with pytest.raises(SweepError, match="columns are not this sweep's"):
        RunsFile(tmp_path / "runs.csv", header[:-1], resume=True)


# --- on a local cluster of two workers -----------------------------------------------

@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client
    from dreamer_drake.sweep.engine import local_cluster
    cluster = local_cluster(2)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def ids_in(path) -> list:
    return [r["id"] for r in read_rows(path)]


def test_smoke_sweep_end_to_end(client, tmp_path):
    from dreamer_drake.sweep.engine import run_sweep
    sweep = load_sweep(SMOKE)
    out = run_sweep(sweep, tmp_path, client=client)
    rows = read_rows(tmp_path / "runs.csv")
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sweep.runs)
    for r in rows:
        assert r["status"] == "ok", r["error"]
        assert r["sim_time_s"] == pytest.approx(1.0) and r["fell"] is False
        assert r["pass"] == (not r["fell"] and r["com_error_max_m"] < 0.05)
        assert r["worker"] and r["run_wall_s"] > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["runs"] == summary["ok"] == 4 and summary["complete"]
    assert summary["passed"] == sum(r["pass"] for r in rows)
    assert [g["ok"] for g in summary["by_parameter"]["push_n"]] == [2, 2]
    assert (tmp_path / "envelope.png").stat().st_size > 10_000
    assert out.written == 4 and not out.interrupted
    # Again without --resume: refused; with it: nothing to run, nothing written twice.
    with pytest.raises(SweepError, match="use --resume"):
        run_sweep(sweep, tmp_path, client=client)
    again = run_sweep(sweep, tmp_path, client=client, resume=True)
    assert again.submitted == 0 and len(ids_in(tmp_path / "runs.csv")) == 4


def test_a_run_that_raises_is_recorded_and_the_sweep_goes_on(client, tmp_path):
    from dreamer_drake.sweep.engine import run_sweep
    path = write(tmp_path, """
base: BASE
duration: 0.2
parameters:
  initial_pose.joints_deg: {values: [{right_j3: 90.0}, {right_j3: 90.0, elbow_typo: 10.0}]}
pass: not fell
""")
    run_sweep(load_sweep(path), tmp_path / "out", client=client)
    rows = {json.dumps(r["initial_pose.joints_deg"], sort_keys=True): r
            for r in read_rows(tmp_path / "out" / "runs.csv")}
    assert len(rows) == 2
    good, bad = rows['{"right_j3": 90.0}'], rows['{"elbow_typo": 10.0, "right_j3": 90.0}']
    assert good["status"] == "ok" and good["sim_time_s"] == pytest.approx(0.2)
    assert bad["status"] == "error" and "elbow_typo" in bad["error"]
    assert bad["pass"] is None and bad["fell"] is None
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (summary["ok"], summary["errors"]) == (1, 1)


def test_a_worker_killed_during_a_run_is_retried_and_every_run_is_there_once(client, tmp_path):
    from dreamer_drake.sweep.engine import run_sweep
    sweep = load_sweep(SMOKE)
    killed = {}

    def kill_a_busy_worker():
        # Wait until a run has been going for 1.5 s (the diagram built, simulating).
        started = {}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            for worker, keys in client.processing().items():
                if keys:
                    started.setdefault(worker, time.monotonic())
                    if time.monotonic() - started[worker] > 1.5:
                        pid = client.run(os.getpid, workers=[worker])[worker]
                        killed.update(worker=worker, pid=pid, keys=list(keys))
                        os.kill(pid, signal.SIGKILL)
                        return
                else:
                    started.pop(worker, None)
            time.sleep(0.1)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    out = run_sweep(sweep, tmp_path, client=client)
    killer.join()
    assert killed, "no worker was busy long enough to be killed"
    rows = read_rows(tmp_path / "runs.csv")
    assert sorted(r["id"] for r in rows) == sorted(r.id for r in sweep.runs)  # once each
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    victim = killed["keys"][0].removeprefix("run-")
    (row,) = [r for r in rows if r["id"] == victim]
    assert not row["worker"].endswith(f"/{killed['pid']}")  # finished by another process
    assert out.written == 4
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it for the next tests


def test_an_interrupted_sweep_leaves_a_file_that_resumes(client, tmp_path):
    from dreamer_drake.sweep.engine import run_sweep
    sweep_path = write(tmp_path, SMOKE.read_text().replace("../balance_push.yaml", "BASE")
                       .replace("duration: 1.0", "duration: 0.5"))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "dreamer_drake.cli", "sweep", str(sweep_path),
                          "--scheduler", client.scheduler.address, "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    runs = out / "runs.csv"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and (not runs.exists() or len(ids_in(runs)) < 1):
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)  # Ctrl-C
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, (stdout, stderr)
    assert "--resume" in stderr
    before = runs.read_text()
    first = ids_in(runs)
    sweep = load_sweep(sweep_path)
    assert 1 <= len(first) < 4 and len(set(first)) == len(first)
    with open(runs, newline="") as f:  # whole rows only
        assert all(len(row) == len(header_for(sweep)) for row in csv.reader(f))
    resumed = run_sweep(sweep, out, client=client, resume=True)
    assert resumed.done_before == len(first) and resumed.submitted == 4 - len(first)
    assert runs.read_text().startswith(before)  # the finished rows kept, not re-run
    assert sorted(ids_in(runs)) == sorted(r.id for r in sweep.runs)
    assert json.loads((out / "summary.json").read_text())["complete"] is True
