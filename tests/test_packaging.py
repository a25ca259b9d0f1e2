"""Packaging: one copy of every data file, all of it shipped as package data."""

from __future__ import annotations

import fnmatch
import subprocess
import tomllib
from importlib import resources
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "src" / "f16rl" / "data"


def _data_files() -> list[Path]:
    return sorted(p for p in DATA.iterdir() if p.is_file() and p.name not in ("__init__.py", "README.md"))


def test_every_data_file_is_package_data_and_readable_through_importlib_resources():
    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["f16rl"]
    for p in _data_files():
        assert any(fnmatch.fnmatch(f"data/{p.name}", g) for g in globs), f"{p.name} is not in package-data"
        assert resources.files("f16rl.data").joinpath(p.name).read_bytes() == p.read_bytes()


def test_no_data_file_has_a_second_copy_in_the_repository():
    tracked = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=False).stdout
    if not tracked:  # not a git checkout (an sdist): nothing to compare
        return
    by_bytes = {p.read_bytes(): p.name for p in _data_files()}
    for name in tracked.decode().split("\0"):
        path = REPO / name
        if not name or path.parent == DATA or not path.is_file():
            continue
        assert path.read_bytes() not in by_bytes, f"{name} duplicates src/f16rl/data/{by_bytes[path.read_bytes()]}"
