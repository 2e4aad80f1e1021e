"""The sweep file: a base scenario, parameters by their `--set` path (a grid of values
and/or random samples), derived values, a duration override and a pass rule over the
metrics. load_sweep() reads and checks it and expands it into its runs, every run's
scenario built and validated before anything runs (docs/sweeps.md is the reference).
"""

from dataclasses import dataclass, field
import hashlib
import itertools
import json
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed
import yaml

from dreamer_drake.scenario.run import make_skills
from dreamer_drake.scenario.scenario import (
    METRIC_NAMES, Scenario, apply_overrides, load_scenario)
from dreamer_drake.sweep.expressions import Expression, ExpressionError

# The metrics a run records and a pass rule may name: the scenario's scalar metrics
# (push_responses is a list: recorded as JSON, not for rules).
RESULT_METRICS = tuple(m for m in METRIC_NAMES if m != "push_responses") + (
    "fell_time_s", "tilt_max_deg")
SWEEP_KEYS = ("name", "description", "base", "duration", "set", "parameters", "derived",
              "samples", "seed", "pass", "report")
DISTRIBUTIONS = ("values", "uniform", "normal", "choice")
RANDOM = ("uniform", "normal", "choice")


class SweepError(ValueError):
    """A bad sweep file: one line naming the file, the field and the value."""


@dataclass
class Parameter:
    key: str  # a --set path (a scenario field) or a plain name (a variable for `derived`)
    kind: str  # one of DISTRIBUTIONS
    args: list
    is_field: bool

    def describe(self):
        return {"kind": self.kind, "args": self.args, "field": self.is_field}


@dataclass
class Run:
    id: str
    params: dict  # parameter key -> value, in the file's order
    overrides: list  # the --set items, in the order applied
    scenario_yaml: str  # the run's whole scenario (yaml_dump_typed)


@dataclass
class Sweep:
    path: Path
    name: str
    description: str
    base_path: Path
    duration: float | None
    fixed: dict
    parameters: list
    derived: list  # (key, Expression, is_field)
    samples: int
    seed: int
    rule: Expression
    heatmap: list  # the two (or one) parameter keys of envelope.png
    metric: str  # the metric whose distribution envelope.png shows
    runs: list = field(default_factory=list)
    duplicates: int = 0  # runs drawn twice with the same parameters (run once)
    fingerprint: str = ""


def yaml_value(value) -> str:
    """A value as YAML text for a --set item (exact floats, 1e-05 stays a float)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30)
    return text.removesuffix("\n...\n").strip()


def canonical(value) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def run_id(params: dict) -> str:
    """A run's id: the hash of its parameter set (names and values, in any order)."""
    return hashlib.sha256(canonical(params).encode()).hexdigest()[:12]


def _number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def _is_field_path(key: str) -> bool:
    return "." in key or "[" in key or key in Scenario.__dataclass_fields__


def _parameter(where, key, spec) -> Parameter:
    if not isinstance(key, str) or not key:
        raise SweepError(f"{where}: a parameter is named by a --set path or a plain name, "
                         f"got {key!r}")
    if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
        raise SweepError(f"{where}.{key}: expected one of {{values: [...]}}, {{uniform: [lo, "
                         f"hi]}}, {{normal: [mean, std]}}, {{choice: [...]}}; got {spec!r}")
    kind, args = next(iter(spec.items()))
    w = f"{where}.{key}.{kind}"
    if not isinstance(args, list) or not args:
        raise SweepError(f"{w}: expected a non-empty list, got {args!r}")
    if kind == "uniform" and not (len(args) == 2 and all(map(_number, args))
                                  and args[0] < args[1]):
        raise SweepError(f"{w}: expected [lo, hi] with lo < hi, got {args!r}")
    if kind == "normal" and not (len(args) == 2 and all(map(_number, args)) and args[1] > 0):
        raise SweepError(f"{w}: expected [mean, std] with std > 0, got {args!r}")
    if kind in ("values", "choice") and len({canonical(a) for a in args}) != len(args):
        raise SweepError(f"{w}: a value is listed twice in {args!r}")
    return Parameter(key, kind, list(args), _is_field_path(key))


def _draw(rng, p: Parameter):
    if p.kind == "uniform":
        return _round(rng.uniform(*p.args))
    if p.kind == "normal":
        return _round(rng.normal(*p.args))
    return p.args[int(rng.integers(len(p.args)))]


def load_sweep(path) -> Sweep:
    """Reads, checks and expands a sweep file; a SweepError names the file and field."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"sweep file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise SweepError(f"{path}: not YAML: {' '.join(str(e).split())}") from None
    try:
        return _load(path, data)
    except (SweepError, ExpressionError) as e:
        raise SweepError(f"{path}: {e}") from None


def _load(path: Path, data) -> Sweep:
    if not isinstance(data, dict):
        raise SweepError(f"expected a mapping with the fields {list(SWEEP_KEYS)}")
    unknown = [k for k in data if k not in SWEEP_KEYS]
    if unknown:
        raise SweepError(f"{unknown[0]}: unknown field; the fields are {list(SWEEP_KEYS)}")
    for required in ("base", "pass"):
        if required not in data:
            raise SweepError(f"{required}: missing (required)")
    base_path = (path.parent / str(data["base"])).resolve()
    try:
        base = load_scenario(base_path)
    except (ValueError, FileNotFoundError) as e:
        raise SweepError(f"base: {e}") from None
    duration = data.get("duration")
    if duration is not None and not (_number(duration) and duration > 0):
        raise SweepError(f"duration: must be a number > 0 (s), got {duration!r}")
    fixed = data.get("set") or {}
    if not isinstance(fixed, dict):
        raise SweepError(f"set: expected a mapping of --set path: value, got {fixed!r}")
    raw = data.get("parameters") or {}
    if not isinstance(raw, dict):
        raise SweepError(f"parameters: expected a mapping of name: {{values|uniform|normal|"
                         f"choice: ...}}, got {raw!r}")
    parameters = [_parameter("parameters", k, v) for k, v in raw.items()]
    raw_derived = data.get("derived") or {}
    if not isinstance(raw_derived, dict):
        raise SweepError(f"derived: expected a mapping of --set path or name: expression, "
                         f"got {raw_derived!r}")
    known = [p.key for p in parameters if p.key.isidentifier()]
    derived = []
    for key, text in raw_derived.items():
        e = Expression(text, kind="value", names=known, where=f"derived.{key}",
                       noun="parameter")
        derived.append((key, e, _is_field_path(str(key))))
        if str(key).isidentifier() and not _is_field_path(key):
            known.append(key)
    used = {n for _, e, _ in derived for n in e.names_used}
    for p in parameters:
        if not p.is_field and p.key not in used:
            raise SweepError(f"parameters.{p.key}: neither a scenario field (a --set path) "
                             "nor a name used in derived")
    randoms = [p for p in parameters if p.kind in RANDOM]
    samples = data.get("samples", 1 if not randoms else None)
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 1):
        raise SweepError(f"samples: must be an integer >= 1 (the draws of the random "
                         f"parameters per grid point), got {samples!r}")
    if samples > 1 and not randoms:
        raise SweepError(f"samples: {samples} draws need a random parameter (uniform, "
                         "normal, choice); a grid alone has one run per point")
    seed = data.get("seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise SweepError(f"seed: must be an integer >= 0, got {seed!r}")
    rule = Expression(data["pass"], kind="rule", names=RESULT_METRICS, where="pass",
                      noun="metric")
    report = data.get("report") or {}
    if not isinstance(report, dict) or any(k not in ("heatmap", "metric") for k in report):
        raise SweepError(f"report: expected {{heatmap: [param, param], metric: name}}, "
                         f"got {report!r}")
    keys = [p.key for p in parameters]
    heatmap = report.get("heatmap", keys[:2])
    if not isinstance(heatmap, list) or not (1 <= len(heatmap) <= 2 or not keys) or \
            any(h not in keys for h in heatmap):
        raise SweepError(f"report.heatmap: expected one or two of the parameters {keys}, "
                         f"got {heatmap!r}")
    numeric = [n for n in rule.names_used if n != "fell"]
    metric = report.get("metric", numeric[0] if numeric else "com_error_max_m")
    if metric not in RESULT_METRICS:
        raise SweepError(f"report.metric: unknown metric '{metric}'; the metrics are "
                         f"{sorted(RESULT_METRICS)}")
    sweep = Sweep(path, str(data.get("name") or path.stem), str(data.get("description", "")),
                  base_path, duration, fixed, parameters, derived, samples, seed, rule,
                  list(heatmap), metric)
    _expand(sweep, base)
    return sweep


def _expand(sweep: Sweep, base: Scenario) -> None:
    grid = [p for p in sweep.parameters if p.kind == "values"]
    randoms = [p for p in sweep.parameters if p.kind in RANDOM]
    rng = np.random.default_rng(sweep.seed)
    head = [f"{k}={yaml_value(v)}" for k, v in sweep.fixed.items()]
    if sweep.duration is not None:
        head.append(f"duration={yaml_value(float(sweep.duration))}")
    head.append("metrics=[]")  # every metric, whatever the base scenario reports
    # Each field path on its own first (a typo named as the sweep file's field, not as
    # a run), with its first value.
    for p in sweep.parameters:
        if p.is_field:
            first = p.args[0]  # a grid or choice value, or a range's low end or mean
            try:
                apply_overrides(base, [f"{p.key}={yaml_value(first)}"])
            except ValueError as e:
                raise SweepError(f"parameters.{p.key}: {e}") from None
    seen = set()
    # Draw by draw over the whole grid, so that the first runs (--max-runs) are a
    # sample of all of it.
    points = list(itertools.product(*(p.args for p in grid)))
    for _ in range(sweep.samples):
        for point in points:
            drawn = {p.key: _draw(rng, p) for p in randoms}
            values = dict(zip((p.key for p in grid), point)) | drawn
            params = {p.key: values[p.key] for p in sweep.parameters}
            rid = run_id(params)
            if rid in seen:
                sweep.duplicates += 1
                continue
            seen.add(rid)
            overrides = head + [f"{p.key}={yaml_value(params[p.key])}"
                                for p in sweep.parameters if p.is_field]
            names = {k: v for k, v in params.items() if k.isidentifier()}
            for key, e, is_field in sweep.derived:
                value = e(names)
                names[key] = value
                if is_field:
                    overrides.append(f"{key}={yaml_value(value)}")
            where = ", ".join(f"{k}={canonical(v)}" for k, v in params.items()) or "the base"
            try:
                scenario = apply_overrides(base, overrides)
                make_skills(scenario)  # as `simulate` does before it runs
                text = yaml_dump_typed(scenario)
            except (ValueError, KeyError) as e:
                raise SweepError(f"run {where}: {e}") from None
            sweep.runs.append(Run(rid, params, overrides, text))
    sweep.fingerprint = hashlib.sha256(canonical({
        "base": yaml_dump_typed(base), "head": head,
        "parameters": [[p.key, p.describe()] for p in sweep.parameters],
        "derived": [[k, e.text] for k, e, _ in sweep.derived],
        "samples": sweep.samples, "seed": sweep.seed}).encode()).hexdigest()[:16]
