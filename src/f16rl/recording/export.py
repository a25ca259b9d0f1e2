"""CSV export of an episode's series (17 significant digits: float64 round-trips exactly)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from f16rl.errors import LogError


def write_csv(series: dict[str, np.ndarray], path: str | os.PathLike) -> None:
    path = Path(path)
    names = list(series)
    table = np.column_stack([np.asarray(series[c], dtype=np.float64) for c in names])
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "w") as f:
            np.savetxt(f, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise LogError(f"cannot write {path}: {exc.strerror}") from None
