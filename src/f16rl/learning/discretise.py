"""Discretisation of a continuous variable into bins over a symmetric domain (Table 4, Fig. 5).

A :class:`Discretiser` maps a value to a bin index (states) and a bin index to a value
(actions). The domain is ``[-domain, +domain]``; values outside fall in the edge bins.

Scaling rule (the paper only shows Fig. 5, so this rule is ours): take the uniform bin
edges on the unit interval, ``u_k = (2k - n) / n`` for ``k = 1 .. n-1``, and map them with
the odd power law ``edge_k = domain * sign(u_k) * |u_k| ** (1 / d)``. ``d = 1`` gives
uniform bins; ``d < 1`` pulls every edge toward zero, so the bins are narrow at the centre
and wide at the edges (d = 0.9 reproduces the look of Fig. 5). The map is odd and
monotone, so the bins stay symmetric and ordered for any ``0 < d <= 1``; for odd ``n`` the
centre bin is ``[-domain * (1/n) ** (1/d), +domain * (1/n) ** (1/d))`` and holds 0.

Action values use the same law on ``w_i = (2i - (n-1)) / (n-1)``, ``i = 0 .. n-1``: the
first and last actions are exactly ``-domain`` and ``+domain`` (full authority) and for odd
``n`` the middle action is exactly 0.

``centred=False`` admits an even ``n_bins`` (no bin or action is then centred on 0): the
same laws give equidistant torques such as the pendulum study's four, ``[-2, -2/3, 2/3, 2]``
(thesis Eq. 5.6) and its even Table 5.3 sweeps.

Bin lookup is ``bisect_right`` on the edges (a value on an edge belongs to the bin above
it; NaN falls in the last bin). The compiled kernels run the same comparisons on the
same edge array, so the Python and compiled lookups agree bit for bit.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from f16rl.errors import ConfigError


def _odd_power(u: np.ndarray, d: float) -> np.ndarray:
    return np.sign(u) * np.abs(u) ** (1.0 / d)


@dataclass(frozen=True)
class Discretiser:
    """``n_bins`` bins over ``[-domain, +domain]`` with centre scaling ``scale_d``;
    ``centred`` (default) requires an odd ``n_bins`` so that a bin is centred on 0."""

    n_bins: int
    domain: float
    scale_d: float = 1.0
    centred: bool = True
    edges: np.ndarray = field(init=False, repr=False, compare=False)
    values: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.n_bins, bool) or not isinstance(self.n_bins, (int, np.integer)) or self.n_bins < 1:
            raise ConfigError(f"n_bins must be a positive odd integer (got {self.n_bins!r})")
        if self.centred and self.n_bins % 2 == 0:
            raise ConfigError(f"n_bins must be odd so that a bin is centred on 0 (got {self.n_bins})")
        if self.n_bins > 255:
            raise ConfigError(f"n_bins must be <= 255 (action indices are uint8; got {self.n_bins})")
        if not np.isfinite(self.domain) or self.domain <= 0.0:
            raise ConfigError(f"domain must be a finite half-width > 0 (got {self.domain!r})")
        if not np.isfinite(self.scale_d) or not 0.0 < self.scale_d <= 1.0:
            raise ConfigError(f"scale_d must be in (0, 1] (got {self.scale_d!r})")
        n = int(self.n_bins)
        k = np.arange(1, n)
        u = (2.0 * k - n) / n
        edges = self.domain * _odd_power(u, self.scale_d)
        if n > 1:
            w = (2.0 * np.arange(n) - (n - 1)) / (n - 1)
            values = self.domain * _odd_power(w, self.scale_d)
        else:
            values = np.zeros(1)
        edges.setflags(write=False)
        values.setflags(write=False)
        object.__setattr__(self, "n_bins", n)
        object.__setattr__(self, "domain", float(self.domain))
        object.__setattr__(self, "scale_d", float(self.scale_d))
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "values", values)

    def index(self, x: float) -> int:
        """Bin index of one value (0 .. n_bins-1); outside the domain -> edge bin."""
        return bisect.bisect_right(self._edge_list, float(x))

    def indices(self, x: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`index`."""
        return np.searchsorted(self.edges, np.asarray(x, dtype=np.float64), side="right")

    def value(self, i: int) -> float:
        """Value of action index ``i``."""
        return float(self.values[i])

    @property
    def _edge_list(self) -> list[float]:
        cached = self.__dict__.get("_edges_cache")
        if cached is None:
            cached = [float(e) for e in self.edges]
            object.__setattr__(self, "_edges_cache", cached)
        return cached

    @property
    def bounds(self) -> np.ndarray:
        """All n_bins+1 bin boundaries including the domain ends (for plots)."""
        return np.concatenate(([-self.domain], self.edges, [self.domain]))
