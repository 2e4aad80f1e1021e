"""A sweep's reports from its runs.csv rows: summary.json, a printed table and
envelope.png. The pass of each run is the sweep file's rule evaluated on the row's
metrics (so a changed rule re-reads the same runs); the pass rate counts the runs that
finished (status ok), the runs that raised are counted apart."""

import json
import math

import numpy as np

from dreamer_drake.sweep.spec import RESULT_METRICS, RANDOM, canonical

Z95 = 1.959963984540054
NUMERIC_BINS = 5


def wilson(passed: int, n: int, z: float = Z95):
    """Wilson score interval of a binomial proportion, [lo, hi]; (None, None) if n = 0."""
    if n == 0:
        return None, None
    p = passed / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def judge(rows, rule) -> list:
    """The rows with 'passed' (True / False; None for an error) from the rule."""
    out = []
    for r in rows:
        r = dict(r)
        r["passed"] = rule({m: r.get(m) for m in RESULT_METRICS}) if r["status"] == "ok" \
            else None
        out.append(r)
    return out


def _counts(rows) -> dict:
    ok = [r for r in rows if r["status"] == "ok"]
    passed = sum(1 for r in ok if r["passed"])
    lo, hi = wilson(passed, len(ok))
    return {"runs": len(rows), "ok": len(ok), "errors": len(rows) - len(ok),
            "passed": passed, "failed": len(ok) - passed,
            "fell": sum(1 for r in ok if r.get("fell")),
            "pass_rate": passed / len(ok) if ok else None, "ci95": [lo, hi]}


class Bins:
    """How one parameter's values are grouped: each value of a grid or choice, or
    NUMERIC_BINS equal bins over the range of a continuous one."""

    def __init__(self, parameter, values):
        self.key = parameter.key
        self.categorical = parameter.kind in ("values", "choice") or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        if self.categorical:
            order = parameter.args if parameter.kind in ("values", "choice") else values
            self.labels = list(dict.fromkeys(canonical(v) for v in order))
        else:
            lo, hi = (parameter.args if parameter.kind == "uniform" else
                      (min(values, default=0.0), max(values, default=1.0)))
            if hi <= lo:
                hi = lo + 1.0
            self.edges = np.linspace(lo, hi, NUMERIC_BINS + 1)
            self.labels = [f"{a:.4g}..{b:.4g}" for a, b in zip(self.edges[:-1], self.edges[1:])]

    def index(self, value) -> int:
        if self.categorical:
            return self.labels.index(canonical(value))
        k = int(np.searchsorted(self.edges, value, side="right")) - 1
        return min(max(k, 0), len(self.labels) - 1)


def summarize(sweep, rows) -> dict:
    rows = judge(rows, sweep.rule)
    summary = {"sweep": sweep.name, "file": str(sweep.path), "pass": sweep.rule.text,
               "planned_runs": len(sweep.runs), "complete": len(rows) >= len(sweep.runs)}
    summary.update(_counts(rows))
    by = {}
    for p in sweep.parameters:
        bins = Bins(p, [r[p.key] for r in rows])
        groups = [[] for _ in bins.labels]
        for r in rows:
            groups[bins.index(r[p.key])].append(r)
        by[p.key] = [{"value": label, **_counts(g)} for label, g in zip(bins.labels, groups)]
    summary["by_parameter"] = by
    values = [r[sweep.metric] for r in rows if r["status"] == "ok"
              and isinstance(r.get(sweep.metric), (int, float))]
    summary["metric"] = {"name": sweep.metric, "n": len(values)} | ({
        "min": float(np.min(values)), "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)), "max": float(np.max(values))} if values else {})
    summary["errors_seen"] = sorted({r["error"] for r in rows if r["status"] == "error"})[:10]
    return summary


def _rate(c) -> str:
    if c["pass_rate"] is None:
        return "-"
    lo, hi = c["ci95"]
    return f"{100 * c['pass_rate']:5.1f} % [{100 * lo:5.1f}, {100 * hi:5.1f}]"


def format_table(summary) -> str:
    lines = [f"sweep {summary['sweep']}: {summary['runs']} of {summary['planned_runs']} runs "
             f"finished ({summary['ok']} ok, {summary['errors']} error); pass rule "
             f"'{summary['pass']}'",
             f"pass rate {_rate(summary)} (95 % Wilson), passed {summary['passed']}, failed "
             f"{summary['failed']} (fell {summary['fell']})"]
    for key, groups in summary["by_parameter"].items():
        lines.append(f"  {key}:")
        width = max([len(g["value"]) for g in groups] + [5])
        for g in groups:
            lines.append(f"    {g['value']:>{width}}  n {g['ok']:4d}  pass {_rate(g)}  fell "
                         f"{g['fell']:3d}  error {g['errors']:3d}")
    m = summary["metric"]
    if m.get("n"):
        lines.append(f"  {m['name']}: min {m['min']:.4g}, median {m['median']:.4g}, "
                     f"95th percentile {m['p95']:.4g}, max {m['max']:.4g} ({m['n']} runs)")
    for e in summary["errors_seen"]:
        lines.append(f"  error: {e}")
    return "\n".join(lines)


def write_reports(sweep, rows, out_dir) -> dict:
    """summary.json and envelope.png in out_dir; returns the summary."""
    summary = summarize(sweep, rows)
    with open(out_dir / "summary.json", "w") as f:
        json.dump(summary, f, indent=2)
    plot_envelope(sweep, judge(rows, sweep.rule), out_dir / "envelope.png")
    return summary


def plot_envelope(sweep, rows, path) -> None:
    """Left: the pass rate over the two heatmap parameters (k/n per cell, falls marked
    with a red x and their count). Right: the chosen metric's distribution, passes and
    failures apart."""
    import matplotlib  # lazy: the Agg backend is chosen when a file is written, not on import
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: after the backend is chosen
    params = {p.key: p for p in sweep.parameters}
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5))
    ok = [r for r in rows if r["status"] == "ok"]
    if sweep.heatmap:
        keys = list(sweep.heatmap)
        xb = Bins(params[keys[0]], [r[keys[0]] for r in rows])
        yb = Bins(params[keys[1]], [r[keys[1]] for r in rows]) if len(keys) > 1 else None
        ny = len(yb.labels) if yb else 1
        n = np.zeros((ny, len(xb.labels)))
        k = np.zeros_like(n)
        fell = np.zeros_like(n)
        for r in ok:
            i, j = (yb.index(r[keys[1]]) if yb else 0), xb.index(r[keys[0]])
            n[i, j] += 1
            k[i, j] += bool(r["passed"])
            fell[i, j] += bool(r.get("fell"))
        rate = np.where(n > 0, k / np.maximum(n, 1), np.nan)
        image = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
        fig.colorbar(image, ax=ax, label="pass rate")
        for i in range(ny):
            for j in range(len(xb.labels)):
                if n[i, j]:
                    ax.text(j, i, f"{int(k[i, j])}/{int(n[i, j])}", ha="center", va="center",
                            fontsize=8)
                if fell[i, j]:
                    ax.plot(j + 0.3, i + 0.3, "x", color="darkred", ms=8, mew=2)
                    ax.text(j + 0.3, i + 0.12, f"{int(fell[i, j])} fell", color="darkred",
                            ha="center", va="top", fontsize=7)
        ax.set_xticks(range(len(xb.labels)), xb.labels, rotation=30, fontsize=8)
        ax.set_xlabel(keys[0])
        if yb:
            ax.set_yticks(range(ny), yb.labels, fontsize=8)
            ax.set_ylabel(keys[1])
        else:
            ax.set_yticks([])
        ax.set_title(f"pass: {sweep.rule.text}", fontsize=9)
    else:
        ax.text(0.5, 0.5, "no parameters", ha="center", transform=ax.transAxes)
    name = sweep.metric
    groups = [("pass", "tab:green", [r[name] for r in ok if r["passed"]]),
              ("fail", "tab:red", [r[name] for r in ok if not r["passed"]])]
    data = [(label, color, [v for v in values if isinstance(v, (int, float))])
            for label, color, values in groups]
    if any(values for _, _, values in data):
        bx.hist([values for _, _, values in data], bins=20, stacked=True,
                color=[c for _, c, _ in data],
                label=[f"{label} ({len(values)})" for label, _, values in data])
        bx.legend()
    bx.set_xlabel(name)
    bx.set_ylabel("runs")
    bx.set_title(f"{sweep.name}: {len(ok)} runs", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
