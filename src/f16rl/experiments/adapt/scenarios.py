"""Named dynamics changes and the scenarios of ``f16rl adapt`` (data/scenarios.toml).

A :class:`Condition` is everything a plant is built from: which plant, which trim point,
which :class:`~f16rl.plants.base.Dynamics`. A :class:`Change` maps one condition to the
changed one; a :class:`Scenario` is a list of changes applied together, with when they hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from f16rl import settings as S
from f16rl.errors import ConfigError, PlantError
from f16rl.plants.base import Dynamics
from f16rl.plants.registry import LINEAR, NONLINEAR_PLANTS
from f16rl.settings import Where

#: change name -> (parameter names, one-line meaning)
CHANGE_KINDS: dict[str, tuple[tuple[str, ...], str]] = {
    "elevator_effectiveness": (("factor",), "elevator moment x factor (> 0)"),
    "cg_shift": (("inches",), "CG shift along body x, in, + aft"),
    "mass_change": (("lb",), "mass added (+) or removed (-), lb"),
    "trim": (("altitude_ft", "speed_fps"), "another trim point (re-trim, re-linearise)"),
    "plant": (("to",), "switch to a nonlinear plant (" + ", ".join(NONLINEAR_PLANTS) + ")"),
}
#: sanity range of a trim point change (JSBSim's F-16 trims comfortably inside it)
TRIM_ALTITUDE_FT = (1000.0, 40000.0)
TRIM_SPEED_FPS = (300.0, 1200.0)


@dataclass(frozen=True)
class Condition:
    """What a plant is built from. ``altitude_ft``/``speed_fps`` None: the committed trim."""

    plant: str = LINEAR
    altitude_ft: float | None = None
    speed_fps: float | None = None
    dynamics: Dynamics = field(default_factory=Dynamics)

    @property
    def default_trim(self) -> bool:
        return self.altitude_ft is None

    def describe(self) -> str:
        trim = "committed trim" if self.default_trim else f"trim {self.altitude_ft:g} ft, {self.speed_fps:g} ft/s"
        d = self.dynamics
        parts = [f"{self.plant} plant", trim]
        if d.elevator_effectiveness != 1.0:
            parts.append(f"elevator x{d.elevator_effectiveness:g}")
        if d.cg_shift_in:
            parts.append(f"CG {d.cg_shift_in:+g} in")
        if d.mass_change_lb:
            parts.append(f"mass {d.mass_change_lb:+g} lb")
        return ", ".join(parts)

    def as_dict(self) -> dict:
        d = self.dynamics
        return {"plant": self.plant, "altitude_ft": self.altitude_ft, "speed_fps": self.speed_fps,
                "elevator_effectiveness": d.elevator_effectiveness, "cg_shift_in": d.cg_shift_in,
                "mass_change_lb": d.mass_change_lb}


@dataclass(frozen=True)
class Change:
    kind: str
    params: tuple[tuple[str, object], ...]

    @property
    def p(self) -> dict:
        return dict(self.params)

    def apply(self, cond: Condition) -> Condition:
        p = self.p
        try:
            if self.kind == "elevator_effectiveness":
                return replace(cond, dynamics=replace(cond.dynamics, elevator_effectiveness=float(p["factor"])))
            if self.kind == "cg_shift":
                return replace(cond, dynamics=replace(cond.dynamics, cg_shift_in=float(p["inches"])))
            if self.kind == "mass_change":
                return replace(cond, dynamics=replace(cond.dynamics, mass_change_lb=float(p["lb"])))
        except PlantError as exc:  # Dynamics validates the ranges
            raise ConfigError(f"change {self.kind}: {exc}") from None
        if self.kind == "trim":
            return replace(cond, altitude_ft=float(p["altitude_ft"]), speed_fps=float(p["speed_fps"]))
        if cond.plant == p["to"]:
            raise ConfigError(f"change plant: the aircraft already flies on the {cond.plant} plant "
                              "(use --plant linear)")
        return replace(cond, plant=str(p["to"]))

    @property
    def dynamics_only(self) -> bool:
        """Changes a plant can take mid-flight (Plant.set_dynamics)."""
        return self.kind in ("elevator_effectiveness", "cg_shift", "mass_change")

    def describe(self) -> str:
        return f"{self.kind}(" + ", ".join(f"{k}={v}" for k, v in self.params) + ")"


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    changes: tuple[Change, ...]
    at_samples: int = 0
    at_time_s: float | None = None

    def apply(self, cond: Condition) -> Condition:
        for c in self.changes:
            cond = c.apply(cond)
        return cond

    def as_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "at_samples": self.at_samples,
                "at_time_s": self.at_time_s, "changes": [{"change": c.kind, **c.p} for c in self.changes]}


def _number(lo: float = -math.inf, hi: float = math.inf, open_lo: bool = False) -> S.Num:
    return S.Num(None if lo == -math.inf else lo, None if hi == math.inf else hi, lo_open=open_lo)


#: change name -> its parameters' specs (CHANGE_KINDS names them)
_CHANGE_SPECS: dict[str, dict[str, S.Spec]] = {
    "elevator_effectiveness": {"factor": _number(0.0, 10.0, open_lo=True)},
    "cg_shift": {"inches": _number(-20.0, 20.0)},
    "mass_change": {"lb": _number(-5000.0, 10000.0)},
    "trim": {"altitude_ft": _number(*TRIM_ALTITUDE_FT), "speed_fps": _number(*TRIM_SPEED_FPS)},
    # the change of plant is the move to a nonlinear aircraft (a study starts on the linear model)
    "plant": {"to": S.Str(NONLINEAR_PLANTS)},
}


def parse_change(raw: dict, where: Where) -> Change:
    if not isinstance(raw, dict) or "change" not in raw:
        raise where.error("", f"expected a table with a 'change' name (one of {', '.join(CHANGE_KINDS)}), "
                              f"got {raw!r}")
    kind = S.value(where, raw, "change", S.Str(tuple(CHANGE_KINDS)))
    specs = _CHANGE_SPECS[kind]
    S.check_keys(where, raw, ("change",) + CHANGE_KINDS[kind][0], CHANGE_KINDS[kind][0])
    return Change(kind, tuple((k, spec.check(where, k, raw[k])) for k, spec in specs.items()))


_SCENARIO_KEYS = ("name", "description", "changes", "at_samples", "at_time_s")


def parse_scenario(raw: dict, where: Where) -> Scenario:
    S.check_keys(where, raw, _SCENARIO_KEYS, ("name", "changes"))
    name = S.value(where, raw, "name", S.Str(min_len=1))
    changes = raw["changes"]
    if not isinstance(changes, list) or not changes:
        raise where.error("changes", f"expected a non-empty list of changes, got {changes!r}")
    parsed = tuple(parse_change(c, where.at(f"changes[{i}]")) for i, c in enumerate(changes))
    at = S.value(where, raw, "at_samples", S.Int(0), 0)
    at_t = S.value(where, raw, "at_time_s", _number(0.0, 600.0), None)
    if at_t is not None and not all(c.dynamics_only for c in parsed):
        raise where.error("at_time_s", "needs changes a plant can take mid-flight "
                                       "(elevator_effectiveness, cg_shift, mass_change)")
    return Scenario(name, S.value(where, raw, "description", S.Str(), ""), parsed, at, at_t)


def load_scenarios(path: str | Path | None = None) -> dict[str, Scenario]:
    """Scenarios by name from ``path`` (default: the shipped data/scenarios.toml); every
    mistake a one-line ConfigError naming the file, the scenario and the key (f16rl.settings),
    a file without any scenario included. The file is read by ``f16rl.settings.load_toml``
    (regular files of at most 1 MB, UTF-8, nested at most MAX_DEPTH deep)."""
    raw, source = S.load_toml(path, "data/scenarios.toml", "scenarios file")
    where = Where(source)
    S.check_keys(where, raw, ("scenario",))
    listed = raw.get("scenario", [])
    if not isinstance(listed, list):
        raise where.error("scenario", f"expected [[scenario]] tables, got {type(listed).__name__}")
    out: dict[str, Scenario] = {}
    for i, s in enumerate(listed):
        w = where.at(f"scenario[{i}]")
        if not isinstance(s, dict):
            raise w.error("", f"expected a [[scenario]] table, got {s!r}")
        sc = parse_scenario(s, w)
        if sc.name in out:
            raise w.error("name", f"scenario {sc.name!r} defined twice")
        out[sc.name] = sc
    if not out:  # an empty file (or one of comments, or `scenario = []`) is a mistake, not an empty list
        raise where.error("", "holds no scenario: expected [[scenario]] tables (name, changes, ...), "
                              "like the packaged f16rl/data/scenarios.toml")
    return out


def get_scenario(name: str, path: str | Path | None = None) -> Scenario:
    scenarios = load_scenarios(path)
    if name not in scenarios:
        raise ConfigError(f"unknown scenario {name!r}; allowed: {', '.join(scenarios)} (f16rl adapt --list)")
    return scenarios[name]
