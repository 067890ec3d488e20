"""Sweep specs: laws x grid axes x Monte Carlo draws, expanded to points.

A spec (YAML; params/sweeps/*.yaml):

    laws: [fuzzy_adaptive_ilc, pd_ilc]     # controller.name values (default: every law)
    iterations: 15
    set: {disturbance.periodic.enabled: true}   # fixed for every point (optional)
    grid:                                  # Cartesian product (optional)
      path.dt: [0.001, 0.0005]
    draws:                                 # Monte Carlo (optional)
      count: 100
      seed: 2023
      parameters:
        nominal.mismatch.m_b: {uniform: [0.85, 1.15]}   # +-15 % of the truth
        friction.viscous: {normal: [0.05, 0.005]}
    params_dir: null                       # another params folder (default: params/)

Any name `--set` takes (every node's parameter) can be a grid axis, a `set` entry or a
drawn parameter. Each point is resolved with `load_experiment` while the spec is expanded,
so a bad spec is refused (`SweepSpecError`, naming the key) before anything runs. A point's
identity is a hash of its fully resolved parameters (`resolved_params`), the same in every
process and for every ordering of the spec.
Size: the spec's grammar, its checks and its expansion to points change together.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from scara_common.config import ParameterError, flatten, to_dict
from scara_control.config import ExperimentConfig, controller_names, load_experiment
from scara_control.overrides import route

SPEC_KEYS = ("laws", "iterations", "set", "grid", "draws", "params_dir")
DRAW_KEYS = ("count", "seed", "parameters")
DISTRIBUTIONS = ("uniform", "normal")
RESERVED = {"controller.name": "laws", "iterations": "iterations"}
HASH_LENGTH = 16


class SweepSpecError(ValueError):
    """A sweep spec that cannot run; the message names the offending key."""


@dataclass(frozen=True)
class Distribution:
    """value = X * (resolved value of `times`, or 1), X ~ uniform(a, b) or normal(a, b)."""

    kind: str  # one of DISTRIBUTIONS
    a: float  # uniform: low; normal: mean
    b: float  # uniform: high; normal: standard deviation
    times: str | None = None

    def sample(self, rng: np.random.Generator, scale: float) -> float:
        x = rng.uniform(self.a, self.b) if self.kind == "uniform" else rng.normal(self.a,
                                                                                  self.b)
        return float(x * scale)


@dataclass(frozen=True)
class Spec:
    """A parsed, checked sweep spec."""

    laws: tuple[str, ...]
    iterations: int
    fixed: Mapping[str, Any] = field(default_factory=dict)
    grid: tuple[tuple[str, tuple[Any, ...]], ...] = ()
    draw_count: int = 0  # 0: no draws
    draw_seed: int = 0
    draws: tuple[tuple[str, Distribution], ...] = ()
    params_dir: Path | None = None

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """The swept parameters (grid axes, then drawn ones): the table's extra columns."""
        return tuple(n for n, _ in self.grid) + tuple(n for n, _ in self.draws)

    def as_dict(self) -> dict[str, Any]:
        """The spec in its normalised YAML form (for summary.json)."""
        doc: dict[str, Any] = {"laws": list(self.laws), "iterations": self.iterations}
        if self.fixed:
            doc["set"] = dict(self.fixed)
        if self.grid:
            doc["grid"] = {n: list(v) for n, v in self.grid}
        if self.draw_count:
            doc["draws"] = {"count": self.draw_count, "seed": self.draw_seed, "parameters": {
                n: {d.kind: [d.a, d.b], **({"times": d.times} if d.times else {})}
                for n, d in self.draws}}
        if self.params_dir is not None:
            doc["params_dir"] = str(self.params_dir)
        return doc


@dataclass(frozen=True)
class Point:
    """One batch-engine run of a sweep."""

    key: str  # hash of the resolved parameters
    law: str
    draw: int  # -1 without draws
    values: Mapping[str, Any]  # the swept parameters' values (grid axes and draws)
    overrides: Mapping[str, Any]  # every --set of this point (set, law, grid, draws)
    config: ExperimentConfig  # resolved; the worker reads no params file


# -- parsing -------------------------------------------------------------------------------
def load_spec(path: str | Path) -> Spec:
    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise SweepSpecError(f"cannot read sweep spec {p}: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise SweepSpecError(f"{p}: not valid YAML: {str(exc).splitlines()[0]}") from exc
    return parse_spec(doc, base_dir=p.parent)


def parse_spec(doc: Any, base_dir: Path | None = None) -> Spec:
    """Spec from its YAML document; SweepSpecError naming the first bad key."""
    if not isinstance(doc, Mapping):
        raise SweepSpecError("a sweep spec must be a mapping of keys (laws, iterations, ...)")
    unknown = sorted(str(k) for k in doc if k not in SPEC_KEYS)
    if unknown:
        raise SweepSpecError(f"unknown key '{unknown[0]}' in sweep spec; valid keys: "
                             f"{', '.join(SPEC_KEYS)}")
    laws = _laws(doc.get("laws", list(controller_names())))
    iterations = doc.get("iterations", 15)
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise SweepSpecError(f"iterations: must be an integer of at least 1, got {iterations!r}")
    fixed = _names("set", doc.get("set") or {})
    grid_doc = _names("grid", doc.get("grid") or {})
    grid = []
    for name, axis in grid_doc.items():
        if not isinstance(axis, list) or not axis:
            raise SweepSpecError(f"grid.{name}: an axis must be a non-empty list of values, "
                                 f"got {axis!r}")
        if name in fixed:
            raise SweepSpecError(f"grid.{name}: also given under 'set'")
        grid.append((name, tuple(axis)))
    count, seed, draws = _draws(doc.get("draws"), set(fixed) | set(grid_doc))
    params_dir = doc.get("params_dir")
    if params_dir is not None:
        params_dir = Path(params_dir)
        if not params_dir.is_absolute() and base_dir is not None:
            params_dir = (base_dir / params_dir).resolve()
        if not params_dir.is_dir():
            raise SweepSpecError(f"params_dir: no such folder {params_dir}")
    return Spec(laws, iterations, fixed, tuple(grid), count, seed, draws, params_dir)


def _laws(value: Any) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise SweepSpecError(f"laws: must be a non-empty list of controller names, got "
                             f"{value!r}")
    for law in value:
        if law not in controller_names():
            raise SweepSpecError(f"laws: unknown controller {law!r}; installed laws: "
                                 f"{', '.join(controller_names())}")
    if len(set(value)) != len(value):
        raise SweepSpecError(f"laws: a law is listed twice in {value}")
    return tuple(value)


def _names(where: str, value: Any) -> dict[str, Any]:
    """A mapping of --set names; refuses a name no node of the cell declares."""
    if not isinstance(value, Mapping):
        raise SweepSpecError(f"{where}: must be a mapping of parameter names, got {value!r}")
    out = {}
    for name, v in value.items():
        name = str(name)
        if name in RESERVED:
            raise SweepSpecError(f"{where}.{name}: set it with the spec's "
                                 f"'{RESERVED[name]}' key")
        try:
            route({name: v})
        except ParameterError as exc:
            raise SweepSpecError(f"{where}.{name}: {exc}") from exc
        out[name] = v
    return out


def _draws(doc: Any, taken: set[str]) -> tuple[int, int, tuple[tuple[str, Distribution], ...]]:
    if doc is None:
        return 0, 0, ()
    if not isinstance(doc, Mapping):
        raise SweepSpecError(f"draws: must be a mapping (count, seed, parameters), got {doc!r}")
    unknown = sorted(str(k) for k in doc if k not in DRAW_KEYS)
    if unknown:
        raise SweepSpecError(f"unknown key 'draws.{unknown[0]}'; valid keys: "
                             f"{', '.join(DRAW_KEYS)}")
    count, seed = doc.get("count"), doc.get("seed", 0)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise SweepSpecError(f"draws.count: must be an integer of at least 1, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepSpecError(f"draws.seed: must be a non-negative integer, got {seed!r}")
    params = _names("draws.parameters", doc.get("parameters") or {})
    if not params:
        raise SweepSpecError("draws.parameters: name at least one parameter to draw")
    out = []
    for name, d in params.items():
        key = f"draws.parameters.{name}"
        if name in taken:
            raise SweepSpecError(f"{key}: also given under 'set' or 'grid'")
        out.append((name, _distribution(key, d)))
    return count, seed, tuple(sorted(out))


def _distribution(key: str, d: Any) -> Distribution:
    if not isinstance(d, Mapping):
        raise SweepSpecError(f"{key}: expected a distribution such as {{uniform: [0.85, 1.15],"
                             f" times: robot.m_b}}, got {d!r}")
    kinds = [k for k in d if k in DISTRIBUTIONS]
    extra = sorted(str(k) for k in d if k not in DISTRIBUTIONS and k != "times")
    if extra or len(kinds) != 1:
        bad = extra[0] if extra else ", ".join(kinds) or "none"
        raise SweepSpecError(f"{key}: unknown distribution '{bad}'; give exactly one of "
                             f"{', '.join(DISTRIBUTIONS)} (and optionally times)")
    kind = kinds[0]
    ab = d[kind]
    if (not isinstance(ab, list) or len(ab) != 2 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
            for v in ab)):
        raise SweepSpecError(f"{key}.{kind}: expected two finite numbers, got {ab!r}")
    a, b = float(ab[0]), float(ab[1])
    if kind == "uniform" and not a <= b:
        raise SweepSpecError(f"{key}.uniform: low {a:g} is above high {b:g}")
    if kind == "normal" and b < 0:
        raise SweepSpecError(f"{key}.normal: standard deviation {b:g} is negative")
    times = d.get("times")
    if times is not None:
        try:
            route({str(times): 0})
        except ParameterError as exc:
            raise SweepSpecError(f"{key}.times: {exc}") from exc
    return Distribution(kind, a, b, None if times is None else str(times))


# -- resolution and expansion -----------------------------------------------------------------
def resolved_params(config: ExperimentConfig) -> dict[str, Any]:
    """Every parameter of a run under its --set name (plain JSON values), plus iterations."""
    flat: dict[str, Any] = {"iterations": config.iterations}
    for prefix, obj in (("controller.", config.controller), ("fuzzy.", config.fuzzy),
                        *((k + ".", v) for k, v in law_sections(config).items()),
                        ("nominal.mismatch.", config.mismatch),
                        ("nominal.", config.nominal_extras),
                        ("robot.", config.robot),
                        ("path.", config.path), ("", config.plant), ("", config.scenario)):
        flat.update(flatten(to_dict(obj), prefix))
    return {k: _plain(v) for k, v in sorted(flat.items())}


def law_sections(config: ExperimentConfig) -> dict[str, Any]:
    """The chosen law's own section and the other sections it reads (not 'fuzzy', always
    there): a point's key does not change when another law is installed."""
    from scara_control.laws import get_law

    spec = get_law(config.controller.name)
    return {spec.namespace: config.law_config,
            **{k: config.sections.get(k, cls()) for k, cls in spec.sections.items()
               if k != "fuzzy"}}


def point_key(config: ExperimentConfig) -> str:
    """Stable hash of the resolved parameters (sorted canonical JSON, sha256)."""
    text = json.dumps(resolved_params(config), sort_keys=True, separators=(",", ":"),
                      allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_LENGTH]


def _plain(v: Any) -> Any:
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    return v


def _load(spec: Spec, overrides: Mapping[str, Any], what: str) -> ExperimentConfig:
    try:
        return load_experiment(None, spec.iterations, overrides, spec.params_dir)
    except ParameterError as exc:
        raise SweepSpecError(f"{what}: {exc}") from exc


def draw_values(spec: Spec, draw: int, base: Mapping[str, Any]) -> dict[str, float]:
    """The drawn values of draw `draw`: a pure function of (seed, draw), whatever the count,
    so draw i is the same draw for every law and grid point (paired comparisons)."""
    rng = np.random.default_rng([spec.draw_seed, draw])
    out = {}
    for name, d in spec.draws:
        scale = 1.0
        if d.times is not None:
            if d.times not in base:
                raise SweepSpecError(f"draws.parameters.{name}.times: unknown parameter "
                                     f"'{d.times}'")
            scale = base[d.times]
            if isinstance(scale, bool) or not isinstance(scale, (int, float)):
                raise SweepSpecError(f"draws.parameters.{name}.times: '{d.times}' is not a "
                                     f"number parameter (got {scale!r})")
        out[name] = d.sample(rng, float(scale))
    return out


def expand(spec: Spec) -> list[Point]:
    """Every point, resolved: for each draw, grid combination and law (in spec order).
    Raises SweepSpecError for a value the parameters refuse, naming the key."""
    names = [n for n, _ in spec.grid]
    base = resolved_params(_load(spec, dict(spec.fixed), "set"))
    for name, axis in spec.grid:  # name the axis value itself when one is refused
        for i, v in enumerate(axis):
            _load(spec, {**spec.fixed, name: v}, f"grid.{name}[{i}] = {v!r}")
    for name, _ in spec.draws:
        if name not in base:
            raise SweepSpecError(f"draws.parameters.{name}: unknown parameter '{name}'")
        if isinstance(base[name], bool) or not isinstance(base[name], (int, float)):
            raise SweepSpecError(f"draws.parameters.{name}: only number parameters can be "
                                 f"drawn; '{name}' is {base[name]!r}")
    combos = list(itertools.product(*(axis for _, axis in spec.grid)))
    bases: dict[tuple[str, int], dict[str, Any]] = {}
    points: list[Point] = []
    for draw in range(spec.draw_count) if spec.draw_count else [-1]:
        for c, combo in enumerate(combos):
            grid_values = dict(zip(names, combo))
            for law in spec.laws:
                over = {**spec.fixed, "controller.name": law, **grid_values}
                drawn: dict[str, float] = {}
                if draw >= 0:
                    if (law, c) not in bases:
                        bases[(law, c)] = resolved_params(_load(spec, over, _what(over)))
                    drawn = draw_values(spec, draw, bases[(law, c)])
                over.update(drawn)
                what = _what(over) + (f" (draw {draw})" if draw >= 0 else "")
                cfg = _load(spec, over, what)
                points.append(Point(point_key(cfg), law, draw, {**grid_values, **drawn},
                                    over, cfg))
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        raise SweepSpecError("grid: two points resolve to the same parameters (a repeated "
                             "axis value or a draw of zero spread)")
    return points


def _what(over: Mapping[str, Any]) -> str:
    return "point " + ", ".join(f"{k}={v!r}" for k, v in over.items())
