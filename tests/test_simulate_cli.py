"""`dreamer-drake simulate`: bad input, and a run end to end.

Bad input fails before simulating, exit code 2, with a one-line message that names the
file, the field and the allowed values: an unknown key (top level or in a section), a
wrong type, a negative duration, an unknown enum value, an unknown skill, a missing
file; `--set` with an unknown field or a wrong type; a bad --duration or --realtime
(out of range, not finite, not a number); --html with --no-meshcat (nothing would
record the replay). A misspelt field, enum value, skill or scenario file gets a "did you
mean"; a bad bool says "expected true or false" (no Python type names); a field's error
points to its row in diagrams/FIELDS.md. load_scenario raises ValueError
(FileNotFoundError for a missing file) with the same message.

End to end: a 0.3 s run with --no-meshcat --metrics-json --plot --log (and a --set):
every file is written, the JSON (strict: no NaN) has every metric, the printed table the
same figures in display units beside the paper's and the paths written, the progress
whole lines (not a terminal); the PNG is a non-blank image, the npz has every probe
signal and the torques on the log's time grid.
"""

import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from dreamer_drake import cli
from dreamer_drake.scenario.metrics_probe import SIGNALS
from dreamer_drake.scenario.scenario import METRIC_NAMES, load_scenario

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"


def dreamer_drake_command() -> list:
    script = Path(sys.executable).parent / "dreamer-drake"
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "dreamer_drake.cli"]


# name -> (file text, strings the message must contain besides the file's path).
BAD_FILES = {
    "unknown_key": ("name: bad\ndurration: 1.0\n",
                    ["scenario.durration", "unknown field", "'duration'", "'terrain'"]),
    "unknown_key_in_section": ("terrain:\n  kind: slope\n  slopedeg: 7\n",
                               ["scenario.terrain.slopedeg", "unknown field", "'slope_deg'"]),
    "wrong_type": ("duration: fast\n", ["scenario.duration", "expected float", "'fast'"]),
    "wrong_type_in_list": ("skills:\n  - name: s\n    levels:\n      - [{type: com, kp: high}]\n",
                           ["scenario.skills[0].levels[0][0].kp", "expected float", "'high'"]),
    "non_scalar": ("duration: [1, 2]\n", ["scenario.duration", "expected float"]),
    "negative_duration": ("duration: -1.0\n", ["scenario.duration", "> 0", "-1.0"]),
    "unknown_terrain": ("terrain: {kind: moon}\n",
                        ["scenario.terrain.kind", "'moon'", "['flat', 'slope', 'tilt']"]),
    "unknown_event": ("events:\n  - {kind: explode, time: 1.0}\n",
                      ["scenario.events[0].kind", "'explode'", "'emergency_stop'"]),
    "yaml_syntax": ("duration: [1,\n", ["line 2"]),
    "not_a_mapping": ("- 1\n- 2\n", ["not a mapping"]),
    "unknown_state_source": ("state_source: magic\n",
                             ["scenario.state_source", "'magic'", "['estimator', 'true_state']"]),
    "misspelt_key": ("terrain:\n  slope_dge: 7\n",
                     ["scenario.terrain.slope_dge", "did you mean 'slope_deg'?"]),
    "misspelt_enum": ("state_source: estimater\n",
                      ["scenario.state_source", "did you mean 'estimator'?"]),
    "bad_bool": ("stop_on_fall: maybe\n",
                 ["scenario.stop_on_fall", "expected true or false", "'maybe'"]),
    "bad_bool_in_list": ("skills:\n  - {name: s, upper_body_enabled: 3}\n",
                         ["scenario.skills[0].upper_body_enabled", "expected true or false"]),
    "bad_plant_enum": ("plant: {discrete_contact_approximation: tamsy}\n",
                       ["scenario.plant.discrete_contact_approximation", "'tamsy'", "'sap'"]),
}
# Found when the skills are made (the CLI checks them before simulating).
BAD_SKILL_FILES = {
    "unknown_initial_skill": ("initial_skill: moonwalk\n",
                              ["initial_skill", "'moonwalk'", "'balance'", "'kinesthetic'"]),
    "unknown_start_skill": ("events:\n  - {kind: start_skill, skill: moonwalk, time: 1}\n",
                            ["events[0].skill", "'moonwalk'", "'hold'"]),
    "unknown_task_type": ("skills:\n  - name: s\n    levels:\n      - [{type: elbow}]\n",
                          ["skills[0]", "'elbow'", "'com'", "'posture'"]),
    "misspelt_initial_skill": ("initial_skill: balanse\n",
                               ["initial_skill", "did you mean 'balance'?"]),
    "unknown_skill_parameter": ("skill_parameters: {balance.com.kpp: 3}\n",
                                ["balance.com.kpp", "unknown parameter 'kpp'"]),
}


@pytest.fixture
def no_simulation(monkeypatch):
    """Fails the test if a simulation is started."""
    import dreamer_drake.scenario.run as run_module

    def forbidden(*args, **kwargs):
        raise AssertionError("the bad input reached the simulation")
    monkeypatch.setattr(run_module, "run", forbidden)
    monkeypatch.setattr(run_module, "build", forbidden)


def simulate_in_process(argv, capsys):
    """cli.main(['simulate', ...]) -> (exit code, stdout, stderr)."""
    try:
        code = cli.main(["simulate", *argv])
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def check_usage_error(code, out, err, must_contain):
    assert code == 2, (code, out, err)
    message = err.strip()
    assert "\n" not in message, f"error is not one line: {message!r}"
    assert message.startswith("dreamer-drake simulate: error: "), message
    for s in must_contain:
        assert s in message, f"{s!r} not in {message!r}"
    # Python's own wording never reaches the user.
    for leak in ("<class", "Traceback", "Error:", '"task'):
        assert leak not in message, f"{leak!r} in {message!r}"
    assert "Meshcat" not in out, out


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_load_scenario_rejects_bad_file(name, tmp_path):
    text, must_contain = BAD_FILES[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    message = str(info.value)
    for s in [str(path)] + must_contain:
        assert s in message, f"{s!r} not in {message!r}"


def test_load_scenario_missing_file(tmp_path):
    path = tmp_path / "nothing_here.yaml"
    with pytest.raises(FileNotFoundError, match="nothing_here.yaml"):
        load_scenario(path)


@pytest.mark.parametrize("name", sorted(BAD_FILES) + sorted(BAD_SKILL_FILES))
def test_simulate_rejects_bad_file_before_simulating(name, tmp_path, capsys, no_simulation):
    text, must_contain = {**BAD_FILES, **BAD_SKILL_FILES}[name]
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    code, out, err = simulate_in_process([str(path), "--no-meshcat"], capsys)
    check_usage_error(code, out, err, [str(path)] + must_contain)


@pytest.mark.parametrize("argv, must_contain", [
    (["nothing_here.yaml"], ["nothing_here.yaml", "not found"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "durration=1"],
     ["--set", "scenario.durration", "unknown field", "'duration'"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "terrain.slopedeg=3"],
     ["--set", "scenario.terrain.slopedeg", "'slope_deg'"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "nosuchsection.x=3"],
     ["--set nosuchsection.x=3", "'nosuchsection'"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "terrain.slope_deg=steep"],
     ["--set", "scenario.terrain.slope_deg", "expected float", "'steep'"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "duration"], ["--set duration", "key=value"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--set", "terrain.slope_deg=25"],
     ["scenario.terrain.slope_deg", "25"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--duration", "-1"], ["--duration", "(0, inf) s"]),
    ([str(DIAGRAMS / "slope_7deg.yaml"), "--html", "x.html"], ["--html", "--no-meshcat"]),
    (["slope_7deg", "--realtime", "-2"], ["--realtime", "-2", "out of range [0, inf)"]),
    (["slope_7deg", "--duration", "inf"], ["--duration", "out of range (0, inf) s"]),
    (["slope_7deg", "--duration", "nan"], ["--duration", "out of range"]),
    (["slope_7deg", "--duration", "soon"], ["--duration", "'soon' is not a number"]),
    (["diagrams/slope7deg.yaml"], ["not found", "did you mean diagrams/slope_7deg.yaml?"]),
    (["slope_7deg", "--set", "terain.slope_deg=3"], ["'terain'", "did you mean 'terrain'?"]),
    (["slope_7deg", "--set", "stop_on_fall=maybe"], ["expected true or false", "'maybe'"]),
], ids=["missing_file", "set_unknown_field", "set_unknown_field_in_section",
        "set_unknown_section", "set_wrong_type", "set_without_value", "set_out_of_range",
        "negative_duration_option", "html_without_meshcat", "negative_realtime",
        "infinite_duration", "nan_duration", "word_duration", "misspelt_scenario_file",
        "set_misspelt_section", "set_bad_bool"])
def test_simulate_rejects_bad_options_before_simulating(argv, must_contain, capsys,
                                                         no_simulation):
    code, out, err = simulate_in_process(argv + ["--no-meshcat"], capsys)
    check_usage_error(code, out, err, must_contain)


@pytest.mark.parametrize("text, field", [
    ("terrain: {kind: moon}\n", "terrain.kind"),
    ("stop_on_fall: maybe\n", "stop_on_fall"),
    ("skills:\n  - name: s\n    levels:\n      - [{type: com, kp: high}]\n",
     "skills[].levels[].kp"),
    ("initial_skill: balanse\n", "initial_skill"),
    ("terrain:\n  slopedeg: 7\n", None),  # an unknown field: its section's heading
])
def test_a_field_error_points_to_its_line_in_fields_md(text, field, tmp_path, capsys,
                                                         no_simulation, monkeypatch):
    """The error names diagrams/FIELDS.md and the line of the field's row there."""
    import re
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    monkeypatch.chdir(ROOT)
    code, out, err = simulate_in_process([str(path), "--no-meshcat"], capsys)
    assert code == 2, err
    m = re.search(r"\(see diagrams/FIELDS.md line (\d+)\)$", err.strip())
    assert m, err
    line = (ROOT / "diagrams" / "FIELDS.md").read_text().splitlines()[int(m.group(1)) - 1]
    expected = f"| `{field}` |" if field else "## TerrainConfig (`terrain.`)"
    assert line.startswith(expected), (line, err)


def test_a_scenario_is_found_by_its_name(capsys, no_simulation):
    """`simulate slope_7deg` is diagrams/slope_7deg.yaml (here stopped by a bad --set)."""
    code, out, err = simulate_in_process(["slope_7deg", "--set", "duration=-1"], capsys)
    check_usage_error(code, out, err, ["scenario.duration", "> 0"])


def test_console_script_exit_code_for_bad_file(tmp_path):
    """The installed command itself: exit code 2, one line on stderr, nothing run."""
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\ndurration: 1.0\n")
    result = subprocess.run(dreamer_drake_command() + ["simulate", str(path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, (result.returncode, result.stdout, result.stderr)
    lines = [l for l in result.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, result.stderr
    assert str(path) in lines[0] and "scenario.durration" in lines[0], lines[0]
    assert "Meshcat" not in result.stdout


# --------------------------------------------------------------------------------------
# End to end

DURATION = 0.3
LOG_PERIOD = 0.02


def _strict_json(text):
    def reject(constant):
        raise ValueError(f"not JSON: {constant}")
    return json.loads(text, parse_constant=reject)


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("simulate")
    files = dict(metrics=out / "metrics.json", plot=out / "run.png", log=out / "run.npz")
    cmd = dreamer_drake_command() + [
        "simulate", str(DIAGRAMS / "hand_rectangle.yaml"), "--duration", str(DURATION),
        "--no-meshcat", "--metrics-json", str(files["metrics"]), "--plot", str(files["plot"]),
        "--log", str(files["log"]), "--set", f"log_period={LOG_PERIOD}"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=900, cwd=out)
    assert result.returncode == 0, (result.returncode, result.stdout, result.stderr)
    return result, files


def test_simulate_end_to_end_writes_the_metrics_json(cli_run):
    result, files = cli_run
    assert "Meshcat" not in result.stdout, "--no-meshcat started Meshcat"
    metrics = _strict_json(files["metrics"].read_text())
    missing = [k for k in METRIC_NAMES if k not in metrics]
    assert not missing, f"metrics JSON lacks {missing}"
    assert metrics["fell"] is False
    assert metrics["sim_time_s"] == pytest.approx(DURATION, abs=1e-9)
    assert metrics["wall_time_s"] > 0
    assert metrics["realtime_factor"] == pytest.approx(
        metrics["sim_time_s"] / metrics["wall_time_s"], rel=1e-9)
    # The hand task of the rectangle skill has a goal from the start; flat ground.
    for key in ("com_error_max_m", "com_error_rms_m", "hand_error_max_m", "hand_error_rms_m",
                "posture_error_final_rad", "base_speed_max_mps", "wheel_slip_max_mps",
                "torque_saturation_fraction"):
        assert isinstance(metrics[key], float) and metrics[key] >= 0, (key, metrics[key])
    assert metrics["distance_climbed_m"] is None  # no ramp
    assert metrics["hand_base_error_max_m"] is None  # no hand-base task
    assert metrics["com_error_max_m"] < 0.05 and metrics["hand_error_max_m"] < 0.05, metrics
    # The same metrics printed as a table in display units, beside the paper's figure
    # and the target (hand_rectangle is a paper experiment), and the files written.
    out = result.stdout
    assert "The paper's experiment hand_rectangle (targets are for the file's full " \
        "length; this run was shortened)" in out, out
    rms_mm = f"{1000 * metrics['hand_error_rms_m']:.3g} mm"
    assert any(l.startswith("hand_error_rms_m") and rms_mm in l and "~5 mm" in l
               and "<= 1 mm" in l for l in out.splitlines()), out
    assert any(l.split() == ["com_error_max_m", f"{100 * metrics['com_error_max_m']:.3g}", "cm"]
               for l in out.splitlines()), out
    experiment = files["plot"].with_name("run_experiment.png")
    assert (f"wrote: metrics {files['metrics']}, plot {files['plot']}, experiment plot "
            f"{experiment}, log {files['log']}") in out, out
    # Not on a terminal: progress as whole lines, the last one at the end of the run.
    progress = [l for l in result.stderr.splitlines() if l.startswith("progress: ")]
    assert progress and progress[-1].startswith(
        f"progress: t =   {DURATION:.2f} s / {DURATION:.2f} s (100 %)"), result.stderr
    assert "\r" not in result.stderr


def test_simulate_end_to_end_writes_the_plot(cli_run):
    from PIL import Image, ImageStat
    _, files = cli_run
    # The main figure and the experiment's beside it.
    for path in (files["plot"], files["plot"].with_name("run_experiment.png")):
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
        image = Image.open(path)
        assert image.width >= 500 and image.height >= 500, image.size
        std = ImageStat.Stat(image.convert("L")).stddev[0]
        assert std > 5, f"{path} looks blank (grey-level std {std:.1f})"


def test_simulate_end_to_end_writes_the_log(cli_run):
    _, files = cli_run
    with np.load(files["log"]) as log:
        keys = set(log.files)
        missing = [k for k in ("t", "torques", *SIGNALS) if k not in keys]
        assert not missing, f"log lacks {missing}"
        t = log["t"]
        # --set log_period took effect: samples every LOG_PERIOD from 0 to DURATION.
        np.testing.assert_allclose(np.diff(t), LOG_PERIOD, atol=1e-9)
        assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(DURATION, abs=1e-9)
        assert log["torques"].shape == (12, len(t))
        assert np.all(np.isfinite(log["torques"]))
        for name in SIGNALS:
            assert log[name].shape == (len(t),), name
        for name in ("com_x", "com_y", "hand_x", "hand_z", "base_z", "tilt_deg"):
            assert np.all(np.isfinite(log[name])), name
        # The hand goal is the rectangle's first vertex (world) at the start.
        np.testing.assert_allclose(
            [log["hand_goal_x"][0], log["hand_goal_y"][0], log["hand_goal_z"][0]],
            [0.3265, -0.2164, 1.0146], atol=1e-6)


def test_benchmark_experiments_writes_metrics_and_plots(tmp_path):
    """`dreamer-drake benchmark --experiments DIR` (here two scenarios, 0.3 s each, two
    processes): per scenario a metrics JSON and two PNG plots, and a summary."""
    import json
    from dreamer_drake.scenario.experiments import run_experiments
    summary = run_experiments(tmp_path, jobs=2, names=("hand_rectangle", "slope_7deg"),
                              duration=0.3)
    for name in ("hand_rectangle", "slope_7deg"):
        m = json.loads((tmp_path / f"{name}.json").read_text())
        assert m["scenario"] == name and m["sim_time_s"] == pytest.approx(0.3, abs=0.02)
        for png in (f"{name}.png", f"{name}_experiment.png"):
            assert (tmp_path / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
        assert summary["runs"][name]["fell"] is False
    assert json.loads((tmp_path / "summary.json").read_text())["jobs"] == 2
    with pytest.raises(ValueError, match="no scenario file"):
        run_experiments(tmp_path, names=("no_such_scenario",))
