"""Trim: known values, untrimmable conditions, trim files and the ``f16rl trim`` command."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from f16rl.errors import ConfigError, TrimError
from f16rl.model import trimfile
from f16rl.model.trimfile import load_trim

from conftest import assert_same_trim_file

pytestmark = pytest.mark.jsbsim
REPO = Path(__file__).resolve().parents[1]
DEFAULT = REPO / "trim" / "f16_h15000ft_v500fps.json"


def test_default_trim_values():
    t = trimfile.load_trim()
    # measured on this F-16 (docs/jsbsim-f16.md): flaps fixed do not move the trim at 4.1 deg
    assert t.alpha_deg == pytest.approx(4.112, abs=0.005)
    assert t.theta_deg == pytest.approx(t.alpha_deg, abs=1e-9)
    assert t.elevator_deg == pytest.approx(-1.351, abs=0.005)
    assert t.thrust_lbf == pytest.approx(2188.6, abs=1.0)
    assert t.mach == pytest.approx(0.473, abs=0.001) and t.qbar_psf == pytest.approx(187.0, abs=0.1)
    assert t.linear_model.V_trim_mps == pytest.approx(152.4)
    assert [r["variable"] for r in json.loads(DEFAULT.read_text())["trim_state"]] == [
        "h", "theta", "V", "alpha", "q", "gamma", "gamma_dot", "T", "delta_e"]


def test_the_default_is_the_packaged_file():
    assert trimfile.default_trim_path() == DEFAULT
    a, b = trimfile.load_trim(), trimfile.load_trim(DEFAULT)
    assert a.point == b.point and np.array_equal(a.linear_model.A, b.linear_model.A)


@pytest.mark.parametrize("alt_ft, speed_fps", [(15000.0, 150.0), (60000.0, 500.0)])
def test_untrimmable_raises_one_line(alt_ft, speed_fps):
    from f16rl.aircraft.trim import TrimCondition, trim

    with pytest.raises(TrimError) as err:
        trim(TrimCondition(alt_ft, speed_fps))
    msg = str(err.value)
    assert "\n" not in msg and f"h = {alt_ft:g} ft" in msg and f"V = {speed_fps:g} ft/s" in msg


def test_cli_regenerates_default_identically_and_prints_tables(tmp_path):
    r = subprocess.run([sys.executable, "-m", "f16rl", "trim", "--out-dir", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    new, old = json.loads((tmp_path / "f16_h15000ft_v500fps.json").read_text()), json.loads(DEFAULT.read_text())
    assert_same_trim_file(new, old)
    assert "Table 1" in r.stdout and "Table 2" in r.stdout and "-0.7621" in r.stdout
    assert r.stderr == ""  # JSBSim silenced
    assert "JSBSim" not in r.stdout.split("Trim:")[0]  # no banner before our output


@pytest.mark.parametrize("flags", [["--speed-fps", "150"], ["--altitude-ft", "60000"]])
def test_cli_untrimmable_exit_2_no_file(tmp_path, flags):
    r = subprocess.run([sys.executable, "-m", "f16rl", "trim", "--out-dir", str(tmp_path), *flags],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert "cannot trim" in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("flags", [["--aircraft", "stevens-lewis", "--speed-fps", "1e-300"], ["--speed-fps", "0"],
                                   ["--speed-fps", "3000"], ["--altitude-ft", "-5000"]])
def test_cli_a_condition_outside_the_envelope_is_one_line_before_any_trim(tmp_path, flags, capsys):
    """A speed near 0 divided by the dynamic pressure in the Stevens & Lewis model: a traceback."""
    from f16rl.cli import main

    assert main(["trim", "--out-dir", str(tmp_path), *flags]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "must be within" in err and list(tmp_path.iterdir()) == []


def test_stevens_lewis_trim_of_a_speed_its_model_divides_by_is_a_trim_error():
    from f16rl.plants import stevens_lewis as SL

    with pytest.raises(TrimError, match="cannot trim"):
        SL.trim(15000.0, 1e-300)


def test_cli_options_change_the_trim(tmp_path):
    from f16rl.cli import main

    argv = ["trim", "--cg-shift-in", "2", "--mass-change-lb", "1000", "--out-dir", str(tmp_path), "--name", "x"]
    assert main(argv) == 0
    t = trimfile.load_trim(tmp_path / "x.json")
    d = trimfile.load_trim()
    assert t.weight_lbs == pytest.approx(d.weight_lbs + 1000.0)
    assert t.cg_x_in == pytest.approx(d.cg_x_in + 2.0, abs=1e-6)
    assert t.alpha_deg > d.alpha_deg  # heavier: more lift needed
    assert main(["trim", "--cg-shift-in", "50", "--out-dir", str(tmp_path)]) == 2


def test_round_trip_and_bad_files(tmp_path):
    t = trimfile.load_trim()
    data = json.loads(DEFAULT.read_text())
    again = trimfile.from_dict(data)
    np.testing.assert_array_equal(again.linear_model.A, t.linear_model.A)
    assert again.point == t.point and again.aircraft_digest == t.aircraft_digest
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ConfigError):
        trimfile.load_trim(tmp_path / "bad.json")
    with pytest.raises(ConfigError):
        trimfile.load_trim(tmp_path / "missing.json")
    data["format"] = "other"
    with pytest.raises(ConfigError):
        trimfile.from_dict(data)


def test_linear_model_for_relinearises():
    from f16rl.aircraft import linear_model_for
    from f16rl.plants.base import Dynamics

    nominal = trimfile.load_trim().linear_model
    heavy = linear_model_for(Dynamics(mass_change_lb=2000.0))
    assert heavy.alpha_trim_deg > nominal.alpha_trim_deg
    assert linear_model_for(Dynamics(mass_change_lb=2000.0)) is heavy  # cached
    same = linear_model_for(h_m=nominal.h_trim_m, V_mps=nominal.V_trim_mps, cg_shift_in=0.0, mass_change_lb=0.0)
    np.testing.assert_allclose(same.A, nominal.A, rtol=1e-9, atol=1e-12)


def _tampered(**change):
    data = json.loads(DEFAULT.read_text())
    for key, value in change.items():
        if key == "A00":
            data["linear_model"]["A"][0][0] = value
        else:
            data[key] = value
    return json.dumps(data)


@pytest.mark.parametrize("content, needle", [
    (b"\xff\xfe", "is not UTF-8 text"),
    (b"[]", "a JSON array, not an object"),
    (b"null", "a JSON null, not an object"),
    (_tampered(condition="x").encode(), "condition is not a table"),
    (_tampered(A00=float("inf")).encode(), "A must be a finite 9x9 matrix"),
    (b"[" * 100000 + b"]" * 100000, "nests arrays or objects too deep"),
])
def test_bad_trim_files_are_one_line_config_errors(tmp_path, content, needle, recwarn):
    """Issue 25 items 11-13: a trim file that is no UTF-8, not an object, has a string for its
    condition, an inf matrix entry or nests too deep: one ConfigError line, no warnings first."""
    path = tmp_path / "t.json"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        load_trim(path)
    assert needle in str(err.value) and "\n" not in str(err.value)
    assert not [w for w in recwarn.list if issubclass(w.category, RuntimeWarning)]


def test_a_trim_path_that_is_no_regular_file_is_refused_not_read(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)  # reading it would block for ever
    for p in (fifo, Path("/dev/zero")):
        with pytest.raises(ConfigError, match="not a regular file"):
            load_trim(p)
