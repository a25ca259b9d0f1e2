"""Atomic file output, shared by every module that writes a file.

A file is written under a temporary name in its target folder and renamed into place, so a
crash, a Ctrl-C or an error never leaves a half-written trim file, report, figure or table.
The temporary file is made by :func:`mkstemp`: unique like :func:`tempfile.mkstemp`, but with the
mode of any other file the process creates (``0o666 & ~umask``, e.g. 0644), not 0600.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def umask() -> int:
    """The process umask, read without changing it where the OS tells it (Linux), else set
    and restored at once."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def new_file_mode() -> int:
    """The mode ``open()`` gives a new file: 0o666 less the umask."""
    return 0o666 & ~umask()


def mkstemp(dir: str | Path, prefix: str = "", suffix: str = "") -> tuple[int, str]:
    """:func:`tempfile.mkstemp` whose file has :func:`new_file_mode` instead of 0600, so that
    renamed into place it is readable like any other output."""
    fd, tmp = tempfile.mkstemp(dir=dir, prefix=prefix, suffix=suffix)
    try:
        os.fchmod(fd, new_file_mode())
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    return fd, tmp


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (parents created)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    return write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | Path, data: Any, indent: int = 1) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=indent))


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (no screen needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: figure formats save_figure writes by the file name's extension (any other name: PNG)
FIGURE_FORMATS = ("png", "pdf", "svg")


def save_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """Save ``fig`` atomically (parents created) and close it: as PDF or SVG when ``path``
    ends in .pdf or .svg, else as PNG."""
    path = Path(path)
    fmt = path.suffix[1:].lower()
    if fmt not in FIGURE_FORMATS:
        fmt = "png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".{fmt}")
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=dpi, format=fmt)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
        pyplot().close(fig)
    return path
