"""The assembled aircraft: built at run time, our channels in place, JSBSim silent."""

import subprocess
import sys
from pathlib import Path

import pytest

from f16rl.aircraft import properties as P
from f16rl.aircraft.assemble import assemble, assembled_xml, stock_root

pytestmark = pytest.mark.jsbsim
REPO = Path(__file__).resolve().parents[1]


def test_no_gpl_file_in_repo():
    stock = (stock_root() / "aircraft" / "f16" / "f16.xml").read_bytes()
    for path in REPO.rglob("*.xml"):
        if ".venv" in path.parts:
            continue
        assert path.read_bytes() != stock
        assert b"<aerodynamics" not in path.read_bytes(), path


def test_assembly_is_deterministic_and_cached(tmp_path, monkeypatch):
    a = assemble()
    assert a.xml_path.is_file()
    data, index = assembled_xml(stock_root() / "aircraft" / "f16" / "f16.xml")
    assert a.xml_path.read_bytes() == data
    text = data.decode()
    assert 'name="Pitch (f16rl direct elevator)"' in text and 'name="Pitch"' not in text
    assert 'name="Leading Edge Flap"' not in text and "fcs/g-load-pid" not in text
    assert list(index) == ["f16rl-mass-change", "f16rl-cg-aft", "f16rl-cg-fwd"]


def test_flaps_stay_fixed_at_high_alpha_and_low_speed():
    from f16rl.plants.jsbsim import JSBSimPlant
    from f16rl.plants.base import Limits

    p = JSBSimPlant(limits=Limits(alpha_max_deg=45.0, nz_max_g=20.0))
    for _ in range(150):
        p.step((0.0, -8.0))
    assert p.get_property(P.ALPHA_RAD) > 0.0873  # past the stock LEF switch (5 deg)
    assert p.get_property(P.LEF_POS_RAD) == 0.0 and p.get_property(P.TEF_POS_RAD) == 0.0


def test_jsbsim_is_silent():
    code = (
        "from f16rl.aircraft.session import Session\n"
        "from f16rl.aircraft.trim import trim, TrimCondition\n"
        "s = Session(); trim()\n"
        "try:\n    trim(TrimCondition(15000.0, 150.0))\nexcept Exception:\n    pass\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
