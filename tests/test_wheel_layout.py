"""The wheel: built from the checkout, installed outside it, it trims and flies from its own files.

The top-level ``aircraft/`` and ``trim/`` go into the wheel as ``f16rl/_aircraft`` and
``f16rl/_trim`` (``pyproject.toml``). This test builds the wheel from a clean copy of the
checkout's files, installs it (``--no-deps``) into a fresh venv in ``tmp_path`` that reuses the
running interpreter's dependencies through a ``.pth`` file (never this checkout's ``src/`` nor an
editable f16rl), and from a temporary working directory runs ``f16rl trim`` and ``f16rl compare``
and a plant flight, checking that the aircraft XML and the default trim were read from inside the
installed package. The build needs setuptools >= 77: the running environment's, else pip fetches
it (build isolation).
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from conftest import assert_same_trim_file

pytestmark = [pytest.mark.slow, pytest.mark.jsbsim]

REPO = Path(__file__).resolve().parents[1]
DEFAULT_TRIM = "f16_h15000ft_v500fps.json"
XML = ("flaps_fixed.xml", "pitch_channel.xml", "pointmasses.xml")

PROBE = """
import json, sys
import numpy as np
import f16rl, f16rl.data
from f16rl.aircraft import assemble
from f16rl.model import trimfile
from f16rl.plants import make_plant

xs = {}
for name in ("linear", "jsbsim"):
    plant = make_plant(name)  # the default trim
    plant.reset()
    for _ in range(50):
        x = plant.step(np.array([0.0, 0.1]))
    xs[name] = x.tolist()
print(json.dumps({"f16rl": f16rl.__file__, "aircraft": str(f16rl.data.aircraft_files()),
                  "trim": str(trimfile.DEFAULT_TRIM_PATH), "digest": assemble.assemble().digest,
                  "trim_name": trimfile.load_trim().name, "x": xs, "sys_path": sys.path}))
"""


def _checkout_copy(dest: Path) -> Path:
    """The checkout's files as git sees them (tracked and new, not ignored): no build/ or egg-info."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                            capture_output=True, check=False).stdout
    if not listed:
        pytest.skip("not a git checkout")
    for name in listed.decode().split("\0"):
        src = REPO / name
        if name and src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def _has_build_backend() -> bool:
    try:
        import setuptools
        import wheel  # noqa: F401
    except ImportError:
        return False
    return int(setuptools.__version__.split(".")[0]) >= 77


def _dependency_paths() -> list[str]:
    """The running interpreter's site-packages (its dependencies), without f16rl's own source."""
    paths = list(site.getsitepackages()) + [sysconfig.get_paths()["purelib"]]
    return [p for p in dict.fromkeys(paths) if Path(p).is_dir() and not (Path(p) / "f16rl").exists()]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = _checkout_copy(tmp / "checkout")
    no_isolation = ["--no-build-isolation"] if _has_build_backend() else []
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", *no_isolation,
                        "-w", str(tmp / "dist"), str(src)], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("f16rl-*.whl")

    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    purelib = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    # the dependencies from the running environment: lines of a .pth only extend sys.path (the
    # .pth files in those folders, e.g. an editable f16rl's, are not run). An f16rl installed there
    # shows through its metadata: --ignore-installed installs the wheel anyway (uninstalling nothing)
    (purelib / "_f16rl_test_deps.pth").write_text("\n".join(_dependency_paths()) + "\n")
    # jsbsim looks for its aircraft in site.getsitepackages() only, i.e. the venv's own: link its package in
    import jsbsim

    (purelib / "jsbsim").symlink_to(Path(jsbsim.__file__).resolve().parent, target_is_directory=True)
    r = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
                        "--ignore-installed", "--no-index", str(wheel)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["F16RL_CACHE"] = str(tmp / "cache")
    work = tmp / "work"
    work.mkdir()
    return {"wheel": wheel, "venv": venv, "py": py, "purelib": purelib, "env": env, "work": work}


def _run(installed, *args, timeout=300):
    r = subprocess.run(list(args), cwd=installed["work"], env=installed["env"], capture_output=True, text=True,
                       timeout=timeout)
    assert r.returncode == 0, (args, r.stdout[-2000:], r.stderr[-2000:])
    return r


def test_the_wheel_carries_aircraft_and_trim_under_the_f16rl_namespace(installed):
    names = set(zipfile.ZipFile(installed["wheel"]).namelist())
    assert {f"f16rl/_aircraft/{n}" for n in XML} <= names
    assert f"f16rl/_trim/{DEFAULT_TRIM}" in names
    from f16rl.plants.registry import AIRCRAFT, PLANTS

    defaults = tuple(PLANTS[a].default_trim for a in AIRCRAFT)  # one committed trim per aircraft
    assert {f"f16rl/_trim/{d}" for d in defaults} <= names
    assert not {n for n in names if n.startswith(("f16rl/_aircraft/", "f16rl/_trim/"))
                and not n.endswith((".xml", *defaults, "__init__.py"))}, "a README or stray file is shipped"
    assert not {n for n in names if n.startswith("f16rl/data/") and n.endswith(".xml") or
                n == f"f16rl/data/{DEFAULT_TRIM}"}, "an old copy in f16rl/data"
    assert not {n for n in names if n.split("/")[0] in ("aircraft", "trim")}, "a top-level package in the wheel"
    for n in XML:
        assert zipfile.ZipFile(installed["wheel"]).read(f"f16rl/_aircraft/{n}") == (REPO / "aircraft" / n).read_bytes()
    assert zipfile.ZipFile(installed["wheel"]).read(f"f16rl/_trim/{DEFAULT_TRIM}") == \
        (REPO / "trim" / DEFAULT_TRIM).read_bytes()


def test_the_installed_wheel_reads_its_own_files_trims_and_flies(installed):
    purelib = installed["purelib"].resolve()
    probe = json.loads(_run(installed, str(installed["py"]), "-c", PROBE).stdout)
    assert Path(probe["f16rl"]).resolve() == purelib / "f16rl" / "__init__.py"
    assert Path(probe["aircraft"]).resolve() == purelib / "f16rl" / "_aircraft"
    assert Path(probe["trim"]).resolve() == purelib / "f16rl" / "_trim" / DEFAULT_TRIM
    on_path = {Path(p).resolve() for p in probe["sys_path"] if p}
    assert not on_path & {REPO.resolve(), (REPO / "src").resolve()}, "the checkout is on the venv's sys.path"
    assert probe["trim_name"] == DEFAULT_TRIM.removesuffix(".json")
    for name, x in probe["x"].items():  # 0.5 s of 0.1 deg elevator: finite, off the trim
        assert all(abs(v) < 1e3 for v in x) and any(v != 0.0 for v in x), (name, x)

    committed = json.loads((REPO / "trim" / DEFAULT_TRIM).read_text())
    assert probe["digest"] == committed["aircraft_digest"]  # the aircraft assembled from the wheel's XML

    f16rl = str(installed["venv"] / "bin" / "f16rl")
    out = installed["work"] / "trim-out"
    _run(installed, f16rl, "trim", "--out-dir", str(out))
    made = json.loads((out / DEFAULT_TRIM).read_text())
    assert_same_trim_file(made, committed)  # to the last bit where no BLAS kernel decides it
    # the default --out-dir is trim/ under the working directory
    _run(installed, f16rl, "trim", "--name", "here")
    assert (installed["work"] / "trim" / "here.json").is_file()

    r = _run(installed, f16rl, "compare", "--duration-s", "1", "--start-s", "0.2", "--unit-s", "0.2", "--no-plot",
             "--out", str(installed["work"] / "logs"))
    assert "log:" in r.stdout and list((installed["work"] / "logs").glob("*/run.mcap"))
