"""What a person reads of a run: progress lines while it runs, and at the end a table
of the metrics in display units, for the paper's experiments the paper's figure and the
target beside ours, and the files written."""

import sys
import time

from dreamer_drake.scenario.metrics import METRIC_INFO


class Progress:
    """Progress of a run to `stream`. On a terminal: one line redrawn in place (a bar,
    simulated time, real-time rate). Elsewhere (a pipe, a log file, nohup): a full line
    when the run starts, then at least every `interval` s of wall time, and at the end,
    so that a long run shows it is alive and when it will end."""

    def __init__(self, duration: float, *, stream=None, tty=None, interval: float = 5.0,
                 clock=time.perf_counter):
        self.duration = duration
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty() if tty is None else tty
        self.interval = interval
        self.clock = clock
        self.start = clock()
        self._last = None

    def _line(self, t: float) -> str:
        wall = self.clock() - self.start
        rate = t / wall if wall > 0 else 0.0
        text = (f"t = {t:6.2f} s / {self.duration:.2f} s ({100 * t / self.duration:3.0f} %), "
                f"real-time x{rate:.2f}")
        if 0 < t < self.duration - 1e-9 and rate > 0:
            text += f", about {(self.duration - t) / rate:.0f} s left"
        return text

    def update(self, t: float) -> None:
        if self.tty:
            bar = int(30 * t / self.duration)
            self.stream.write(f"\r[{'#' * bar}{'.' * (30 - bar)}] {self._line(t)}   ")
        else:
            if t >= self.duration:
                return  # finish() writes the last line
            now = self.clock()
            if self._last is not None and now - self._last < self.interval:
                return
            self._last = now
            self.stream.write(f"progress: {self._line(t)}\n")
        self.stream.flush()

    def finish(self, t: float) -> None:
        if self.tty:
            self.stream.write("\n")
        else:
            self.stream.write(f"progress: {self._line(t)}, done\n")
        self.stream.flush()


# The paper's experiments: per scenario file (diagrams/<name>.yaml), the metrics to
# show beside the paper's figure and the target the project sets (README's results
# table; tests/test_paper_experiments.py asserts them on shortened runs): (metric, the
# paper's figure, comparison, target in the metric's SI unit). A None comparison: a
# target that is not a bound on this run alone (said in the paper column).
PAPER_EXPERIMENTS = {
    "hand_rectangle": [("fell", "no fall", "==", False),
                       ("hand_error_rms_m", "~5 mm (Fig. 5)", "<=", 0.001),
                       ("hand_error_max_m", "~5 mm (Fig. 5)", "<=", 0.003)],
    "balance_tilt": [("fell", "no fall", "==", False),
                     ("com_error_max_m", "8 cm at ~+-30 deg (Fig. 4)", "<=", 0.04)],
    "balance_tilt_no_com": [
        ("com_error_max_m", "~25 cm (Fig. 4); ours: a fall or at least twice "
                            "balance_tilt's", None, None)],
    "posture_stability": [
        ("posture_error_final_rad", "converges (section 5); the NLP minimum is 0.313 rad",
         None, None)],
    "posture_stability_projection": [
        ("posture_error_final_rad", "stalls (section 5)", None, None)],
    "slope_7deg": [("fell", "no fall (Fig. 6)", "==", False),
                   ("distance_climbed_m", "~0.9 m (Fig. 6)", ">=", 0.7),
                   ("base_speed_max_mps", "<= 0.35 m/s (Fig. 6)", "<=", 0.52),
                   ("com_error_max_m", "-", "<=", 0.03)],
    "slope_16deg": [("fell", "no fall (Fig. 9)", "==", False),
                    ("com_error_max_m", "- (the static floor is 7.7 cm)", "<=", 0.03)],
    "slope_max": [("fell", "(not stated)", "==", False),
                  ("tilt_max_deg", "(not stated)", ">=", 15.5)],
    "upper_body_compliance": [("fell", "yields, resumes (Fig. 10)", "==", False)],
}


def _display(name: str, value) -> tuple[str, str]:
    """(value in the metric's display unit, that unit)."""
    info = METRIC_INFO.get(name)
    unit, scale = (info.unit, info.scale) if info else ("", 1.0)
    if value is None:
        return "-", unit
    if isinstance(value, bool):
        return ("yes" if value else "no"), unit
    if isinstance(value, (int, float)):
        v = value * scale
        return (f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"), unit
    return str(value), unit


def _met(value, op, target) -> str:
    if op is None or value is None:
        return "-"
    if op == "==":
        ok = value == target
    elif op == "<=":
        ok = value <= target
    else:
        ok = value >= target
    return "yes" if ok else "NO"


def _target_text(name, op, target) -> str:
    if op is None:
        return "-"
    if op == "==":
        return "no" if target is False else str(target)
    value, unit = _display(name, target)
    return f"{op} {value} {unit}".strip()


def format_metrics(metrics: dict, scenario_name: str = "", *, shortened: bool = False) -> str:
    """The metrics as a table (name, value in its display unit, unit); for a paper experiment
    first its rows beside the paper's figure and the target, with whether it is met.
    shortened: the run was cut (--duration), said beside the targets."""
    lines = []
    rows = PAPER_EXPERIMENTS.get(scenario_name)
    if rows:
        note = " (targets are for the file's full length; this run was shortened)" \
            if shortened else ""
        lines.append(f"The paper's experiment {scenario_name}{note}:")
        table = [("metric", "ours", "paper", "target", "met")]
        for name, paper, op, target in rows:
            value, unit = _display(name, metrics.get(name))
            table.append((name, f"{value} {unit}".strip(), paper,
                          _target_text(name, op, target), _met(metrics.get(name), op, target)))
        lines += _columns(table) + [""]
    # Meanings are in docs/skills.md (the table stays terminal-wide).
    table = [("metric", "value", "unit")]
    for name, value in metrics.items():
        if name == "push_responses" or (name == "fell_time_s" and value is None):
            continue
        shown, unit = _display(name, value)
        table.append((name, shown, unit))
    lines += _columns(table)
    pushes = metrics.get("push_responses") or []
    if pushes:
        lines += ["", "Pushes (the hand's deviation from its goal):"]
        table = [("push", "body", "at (s)", "before (mm)", "peak (mm)", "back within 5 mm (s)")]
        for k, p in enumerate(pushes):
            mm = lambda v: "-" if v is None else f"{1000 * v:.3g}"
            table.append((str(k), p["body"], f"{p['start_time_s']:.2f}",
                          mm(p["deviation_before_m"]), mm(p["peak_deviation_m"]),
                          "not back" if p["return_time_s"] is None
                          else f"{p['return_time_s']:.2f}"))
        lines += _columns(table)
    return "\n".join(lines)


def _columns(table) -> list:
    widths = [max(len(row[k]) for row in table) for k in range(len(table[0]))]
    out = []
    for j, row in enumerate(table):
        out.append("  ".join(c.ljust(w) for c, w in zip(row, widths)).rstrip())
        if j == 0:
            out.append("  ".join("-" * w for w in widths))
    return out


def format_files(files: dict) -> str:
    """'wrote: what PATH, ...' for the files a run wrote ({what: path}), or ''."""
    written = [f"{what} {path}" for what, path in files.items() if path]
    return ("wrote: " + ", ".join(written)) if written else ""

