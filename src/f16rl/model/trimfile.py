"""Trim files: ``trim/<name>.json`` with the trim (Table 1 layout), the linear model and modes.

A trim file holds everything a plant needs at its operating point, so the linear plant and
the learning code never touch JSBSim: the trim state in the layout of the thesis' Table 1
(variable, value, unit, SI value, SI unit, description), elevator, throttle, thrust, Mach,
dynamic pressure, the JSBSim version and the digest of the assembled aircraft, the 9-state
linear model (Eq. 6-8) and the eigenmode table (Table 2 layout). No timestamps: the same
command regenerates the same bytes.

The default trim point is the checkout's ``trim/f16_h15000ft_v500fps.json`` (the only copy),
which the wheel carries inside the package as ``f16rl/_trim/f16_h15000ft_v500fps.json``; it is
read with :mod:`importlib.resources` (:func:`f16rl.data.trim_files`), so a non-editable install
reads its own copy: :func:`load_trim` without a path reads it. ``f16rl trim`` writes new trim
files into :data:`DEFAULT_TRIM_OUT_DIR` (``trim/`` under the working directory); run from the
checkout's root, ``f16rl trim`` regenerates the committed default identically (same bytes).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from f16rl.data import trim_files
from f16rl.errors import ConfigError
from f16rl.model import states
from f16rl.model.linear import LinearModel
from f16rl.fileio import write_text_atomic

FORMAT = "f16rl-trim/1"
DEFAULT_TRIM_NAME = "f16_h15000ft_v500fps"
#: where ``f16rl trim`` writes by default: ``trim/`` under the working directory
DEFAULT_TRIM_OUT_DIR = Path("trim")


def packaged_trim():
    """The shipped default trim file as an :mod:`importlib.resources` Traversable."""
    return trim_files().joinpath(f"{DEFAULT_TRIM_NAME}.json")


def default_trim_path() -> Path:
    """The shipped default trim file's path (a real file for any installed, unzipped package)."""
    return Path(str(packaged_trim()))


DEFAULT_TRIM_PATH = default_trim_path()
PACKAGED_TRIM_PATH = DEFAULT_TRIM_PATH


@dataclass(frozen=True)
class TrimPoint:
    """A straight-and-level trim of the assembled F-16 (absolute values, JSBSim units)."""

    altitude_ft: float  # requested condition
    speed_fps: float
    cg_shift_in: float
    mass_change_lb: float
    elevator_effectiveness: float
    h_ft: float  # trimmed state
    V_fps: float
    alpha_rad: float
    theta_rad: float
    q_rad_s: float
    gamma_rad: float
    u_fps: float
    w_fps: float
    thrust_lbf: float
    elevator_deg: float  # actuator output (reported delta_e)
    pitch_trim_cmd_norm: float  # what JSBSim's trim set (elevator_deg / 25)
    throttle_cmd_norm: float
    mach: float
    qbar_psf: float
    weight_lbs: float
    cg_x_in: float
    thrust_map_idle_lbf: float = float("nan")  # T = idle + gain * pos^2 at this trim
    thrust_map_gain_lbf: float = float("nan")

    @property
    def h_m(self) -> float:
        return self.h_ft * states.FT_TO_M

    @property
    def V_mps(self) -> float:
        return self.V_fps * states.FT_TO_M

    @property
    def alpha_deg(self) -> float:
        return math.degrees(self.alpha_rad)

    @property
    def theta_deg(self) -> float:
        return math.degrees(self.theta_rad)

    @property
    def gamma_deg(self) -> float:
        return math.degrees(self.gamma_rad)


def table1(p: TrimPoint) -> list[dict]:
    """The trim state in the layout of the thesis' Table 1."""
    rows = [
        ("h", p.h_ft, "ft", p.h_m, "m", "Altitude"),
        ("theta", p.theta_rad, "rad", p.theta_deg, "deg", "Pitch"),
        ("V", p.V_fps, "ft/s", p.V_mps, "m/s", "Velocity"),
        ("alpha", p.alpha_rad, "rad", p.alpha_deg, "deg", "Angle of attack"),
        ("q", p.q_rad_s, "rad/s", math.degrees(p.q_rad_s), "deg/s", "Pitch rate"),
        ("gamma", p.gamma_rad, "rad", p.gamma_deg, "deg", "Flight path angle"),
        ("gamma_dot", 0.0, "rad/s", 0.0, "deg/s", "Flight path angular speed"),
        ("T", p.thrust_lbf, "lbf", p.thrust_lbf * states.LBF_TO_N, "N", "Thrust"),
        ("delta_e", p.elevator_deg, "deg", p.elevator_deg, "deg", "Elevator deflection"),
    ]
    keys = ("variable", "value", "unit", "si_value", "si_unit", "description")
    return [dict(zip(keys, r)) for r in rows]


@dataclass(frozen=True)
class TrimFile:
    """A loaded trim file: the trim, its linear model, eigenmodes and provenance."""

    name: str
    point: TrimPoint
    linear_model: LinearModel
    modes: list
    jsbsim_version: str
    aircraft_digest: str
    meta: dict

    def __getattr__(self, item: str):
        # trim values read as attributes of the file (trim.alpha_deg, trim.thrust_lbf, ...)
        if item.startswith("_") or item in ("point",):
            raise AttributeError(item)
        return getattr(self.point, item)


def _linear_dict(model: LinearModel) -> dict:
    return {
        "states": list(states.STATE_NAMES),
        "state_units": list(states.STATE_UNITS),
        "inputs": list(states.INPUT_NAMES),
        "input_units": list(states.INPUT_UNITS),
        "A": model.A.tolist(),
        "B": model.B.tolist(),
        "meta": model.meta,
    }


def to_dict(name: str, point: TrimPoint, model: LinearModel, modes: list, jsbsim_version: str,
            aircraft_digest: str, meta: dict) -> dict:
    return {
        "format": FORMAT,
        "name": name,
        "condition": {
            "altitude_ft": point.altitude_ft,
            "speed_fps": point.speed_fps,
            "cg_shift_in": point.cg_shift_in,
            "mass_change_lb": point.mass_change_lb,
            "elevator_effectiveness": point.elevator_effectiveness,
        },
        "trim_state": table1(point),
        "elevator_deg": point.elevator_deg,
        "throttle_cmd_norm": point.throttle_cmd_norm,
        "thrust_lbf": point.thrust_lbf,
        "mach": point.mach,
        "qbar_psf": point.qbar_psf,
        "jsbsim_version": jsbsim_version,
        "aircraft_digest": aircraft_digest,
        "trim_point": asdict(point),
        "linear_model": _linear_dict(model),
        "modes": modes,
        "meta": meta,
    }


def dumps(data: dict) -> str:
    # repr-exact floats and a fixed key order: regenerating gives the same bytes
    return json.dumps(data, indent=1, allow_nan=True) + "\n"


def write_trim(path: Path, data: dict) -> Path:
    """Write atomically (temp name, then os.replace): never a half-written file."""
    return write_text_atomic(path, dumps(data))


def linear_model_from(point: TrimPoint, A, B, meta: dict | None = None, description: str = "") -> LinearModel:
    return LinearModel(
        A=np.asarray(A, dtype=float), B=np.asarray(B, dtype=float),
        h_trim_m=point.h_m, V_trim_mps=point.V_mps, alpha_trim_deg=point.alpha_deg,
        thrust_trim_lbf=point.thrust_lbf, elevator_trim_deg=point.elevator_deg,
        description=description, meta=dict(meta or {}),
    )


def from_dict(data: dict, source: str = "<dict>") -> TrimFile:
    """The trim file of a parsed JSON document; ConfigError (one line naming ``source``) if it is
    not one. Numbers are checked here under np.errstate: a bad entry is that one line, never a
    numpy RuntimeWarning printed before it."""
    with np.errstate(all="ignore"):
        return _from_dict(data, source)


def _from_dict(data: dict, source: str) -> TrimFile:
    if not isinstance(data, dict):
        kind = "null" if data is None else {list: "array", str: "string", bool: "boolean"}.get(type(data), "number")
        raise ConfigError(f"{source}: not an f16rl trim file (a JSON {kind}, not an object)")
    if data.get("format") != FORMAT:
        raise ConfigError(f"{source}: not an f16rl trim file (format {data.get('format')!r}, expected {FORMAT!r})")
    try:
        known = {f.name for f in fields(TrimPoint)}
        point = TrimPoint(**{k: float(v) for k, v in data["trim_point"].items() if k in known})
        if not isinstance(data.get("condition"), dict):
            raise ConfigError(f"{source}: malformed trim file (condition is not a table)")
        lin = data["linear_model"]
        if list(lin["states"]) != list(states.STATE_NAMES) or list(lin["inputs"]) != list(states.INPUT_NAMES):
            raise ConfigError(f"{source}: linear model states/inputs differ from f16rl.model.states")
        for key, shape in (("A", (states.N_STATES, states.N_STATES)), ("B", (states.N_STATES, states.N_INPUTS))):
            m = np.asarray(lin[key], dtype=float)
            if m.shape != shape or not np.all(np.isfinite(m)):
                # before any arithmetic on it: a NaN or inf entry would only warn, later, far away
                raise ConfigError(f"{source}: linear model {key} must be a finite {shape[0]}x{shape[1]} matrix")
        model = linear_model_from(point, lin["A"], lin["B"], lin.get("meta", {}),
                                  description=f"{data['name']} ({source})")
        phi, gam = model.rk4()
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(gam))):
            # finite entries whose 100 Hz step overflows (A x 1e160): every flight would be NaN
            raise ConfigError(f"{source}: the linear model's 100 Hz step is not finite (entries too large)")
        return TrimFile(
            name=data["name"], point=point, linear_model=model, modes=list(data.get("modes", [])),
            jsbsim_version=data["jsbsim_version"], aircraft_digest=data["aircraft_digest"],
            meta=dict(data.get("meta", {})),
        )
    except (KeyError, TypeError, ValueError, OverflowError) as exc:  # Overflow: a JSON integer past 1e308
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{source}: malformed trim file ({type(exc).__name__}: {exc})") from None


def load_trim(path: str | os.PathLike | None = None) -> TrimFile:
    """Read a trim file (default: the shipped one); ConfigError if missing or malformed."""
    p = Path(path) if path is not None else default_trim_path()
    if path is not None:
        from f16rl.settings import read_text

        # a regular file of UTF-8 text of at most 1 MB (a FIFO would hang, /dev/zero fill memory)
        text = read_text(p, "trim file")
    else:
        try:
            text = packaged_trim().read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"cannot read trim file {p}: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"trim file {p} is not valid JSON (line {exc.lineno})") from None
    except RecursionError:
        raise ConfigError(f"trim file {p} nests arrays or objects too deep: not a trim file") from None
    return from_dict(data, source=str(p))
