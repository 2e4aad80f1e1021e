"""What a person reads of a run (scenario/report.py): progress lines off a terminal at
least every interval of wall time, a bar redrawn in place on one; the metrics table in
display units with the paper's figure and the target for a paper experiment, and
whether the target is met; the files written. Every metric has a unit and a meaning."""

import io

from dreamer_drake.scenario.metrics import METRIC_INFO
from dreamer_drake.scenario.report import PAPER_EXPERIMENTS, Progress, format_files, \
    format_metrics
from dreamer_drake.scenario.scenario import METRIC_NAMES


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_progress_off_a_terminal_prints_a_line_every_interval():
    clock, out = Clock(), io.StringIO()
    p = Progress(10.0, stream=out, tty=False, interval=5.0, clock=clock)
    for k in range(1, 41):  # 0.25 s of simulated time per 1 s of wall time
        clock.now += 1.0
        p.update(0.25 * k)
    p.finish(10.0)
    lines = out.getvalue().splitlines()
    # The first update, then one per 5 s of wall time (40 s), the last at the end.
    assert len(lines) == 1 + 7 + 1, lines
    assert lines[0] == "progress: t =   0.25 s / 10.00 s (  2 %), real-time x0.25, " \
                       "about 39 s left", lines[0]
    assert lines[-1] == "progress: t =  10.00 s / 10.00 s (100 %), real-time x0.25, done"
    assert "\r" not in out.getvalue()


def test_progress_on_a_terminal_redraws_one_line():
    clock, out = Clock(), io.StringIO()
    p = Progress(2.0, stream=out, tty=True, clock=clock)
    for k in range(1, 5):
        clock.now += 1.0
        p.update(0.5 * k)
    p.finish(2.0)
    text = out.getvalue()
    assert text.count("\r") == 4 and text.endswith("\n") and text.count("\n") == 1
    assert "[###############...............] t =   1.00 s" in text


def test_metrics_table_has_units_and_the_paper_beside_ours():
    m = {"fell": False, "sim_time_s": 40.0, "hand_error_rms_m": 0.00047,
         "hand_error_max_m": 0.0042, "com_error_max_m": 0.0123, "wheel_slip_fraction": 0.02,
         "distance_climbed_m": None, "push_responses": []}
    text = format_metrics(m, "hand_rectangle")
    lines = text.splitlines()
    assert lines[0] == "The paper's experiment hand_rectangle:"
    row = next(l for l in lines if l.startswith("hand_error_rms_m") and "paper" not in l)
    assert row.split() == ["hand_error_rms_m", "0.47", "mm", "~5", "mm", "(Fig.", "5)",
                           "<=", "1", "mm", "yes"], row
    row = next(l for l in lines if l.startswith("hand_error_max_m"))
    assert row.split()[-1] == "NO", row  # 4.2 mm over the 3 mm target
    assert any(l.split() == ["com_error_max_m", "1.23", "cm"] for l in lines), text
    assert any(l.split() == ["wheel_slip_fraction", "2", "%"] for l in lines), text
    assert any(l.split() == ["distance_climbed_m", "-", "m"] for l in lines), text
    # Not a paper experiment: the metrics only.
    assert "paper" not in format_metrics(m, "my_scenario")
    assert "shortened" in format_metrics(m, "hand_rectangle", shortened=True)


def test_push_responses_are_a_table_in_mm():
    m = {"fell": False, "push_responses": [
        {"body": "thorax_link", "start_time_s": 2.8, "deviation_before_m": 0.0009,
         "peak_deviation_m": 0.033, "return_time_s": 0.36},
        {"body": "right_forearm_link", "start_time_s": 6.0, "deviation_before_m": None,
         "peak_deviation_m": 0.05, "return_time_s": None}]}
    lines = format_metrics(m).splitlines()
    assert any(l.split() == ["0", "thorax_link", "2.80", "0.9", "33", "0.36"] for l in lines)
    assert any(l.split() == ["1", "right_forearm_link", "6.00", "-", "50", "not", "back"]
               for l in lines), lines


def test_files_written_are_named():
    assert format_files({"metrics": "m.json", "replay": None, "plot": "p.png"}) == \
        "wrote: metrics m.json, plot p.png"
    assert format_files({"metrics": None}) == ""


def test_every_metric_has_a_unit_and_a_meaning():
    for name in set(METRIC_NAMES) | {"fell_time_s", "tilt_max_deg"}:
        assert name in METRIC_INFO and METRIC_INFO[name].meaning, name
    from dreamer_drake.scenario.scenario import DIAGRAMS
    for name, rows in PAPER_EXPERIMENTS.items():
        assert (DIAGRAMS / f"{name}.yaml").is_file(), name
        for metric, paper, op, target in rows:
            assert metric in METRIC_INFO, (name, metric)
            assert op in (None, "==", "<=", ">="), (name, op)
