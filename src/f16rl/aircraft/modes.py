"""Eigenmodes of the 9-state model in the layout of the thesis' Table 2, paper values beside ours."""

from __future__ import annotations

import math

import numpy as np

from f16rl.model.linear import LinearModel

#: Table 2 of the thesis (Stevens & Lewis F-16 at 15000 ft, 500 ft/s)
PAPER_MODES = {
    "short period": {"eigenvalue": complex(-0.7621, 1.2051), "damping": 0.5345, "frequency_rad_s": 1.4259,
                     "period_s": 5.2},
    "phugoid": {"eigenvalue": complex(-0.0039, 0.0843), "damping": 0.0462, "frequency_rad_s": 0.0844, "period_s": 76.3},
}


def _row(lam: complex, mode: str) -> dict:
    wn = abs(lam)
    zeta = -lam.real / wn if wn > 0 else float("nan")
    period = 2.0 * math.pi / abs(lam.imag) if lam.imag != 0 else float("inf")
    row = {
        "mode": mode, "eigenvalue_re": lam.real, "eigenvalue_im": abs(lam.imag),
        "damping": zeta, "frequency_rad_s": wn, "period_s": period,
    }
    paper = PAPER_MODES.get(mode)
    if paper:
        row["paper"] = {
            "eigenvalue_re": paper["eigenvalue"].real, "eigenvalue_im": paper["eigenvalue"].imag,
            "damping": paper["damping"], "frequency_rad_s": paper["frequency_rad_s"], "period_s": paper["period_s"],
        }
    return row


def eigenmodes(model: LinearModel) -> list[dict]:
    """Short period and phugoid (the two oscillatory pairs, fastest first), then the real modes."""
    lam = np.linalg.eigvals(model.A)
    osc = sorted((complex(x) for x in lam if x.imag > 1e-9), key=abs, reverse=True)
    if len(osc) != 2:
        names = [f"oscillatory {i + 1}" for i in range(len(osc))]
    else:
        names = ["short period", "phugoid"]
    rows = [_row(x, n) for x, n in zip(osc, names)]
    real = sorted(float(x.real) for x in lam if abs(x.imag) <= 1e-9)
    rows += [_row(complex(x, 0.0), "real") for x in real]
    return rows


def _fmt_eig(re: float, im: float) -> str:
    return f"{re:.4f} +/- {im:.4f}i" if im else f"{re:.4f}"


def format_table2(rows: list[dict]) -> str:
    """Table 2 (eigenvalue, mode, damping, natural frequency, period), ours then the paper's."""
    head = (f"{'Eigenvalue':<22} {'Mode':<13} {'Damping':>8} {'wn 1/s':>8} {'Period s':>9}   "
            f"{'paper eigenvalue':<22} {'zeta':>7} {'wn':>7} {'T':>6}")
    lines = [head, "-" * len(head)]
    for r in rows:
        if r["mode"] == "real":
            continue
        p = r.get("paper")
        ours = (f"{_fmt_eig(r['eigenvalue_re'], r['eigenvalue_im']):<22} {r['mode']:<13} {r['damping']:8.4f} "
                f"{r['frequency_rad_s']:8.4f} {r['period_s']:9.1f}")
        theirs = (f"   {_fmt_eig(p['eigenvalue_re'], p['eigenvalue_im']):<22} {p['damping']:7.4f} "
                  f"{p['frequency_rad_s']:7.4f} {p['period_s']:6.1f}" if p else "")
        lines.append(ours + theirs)
    real = [f"{r['eigenvalue_re']:.4g}" for r in rows if r["mode"] == "real"]
    if real:
        lines.append("real eigenvalues (altitude, engine lag, actuator, gamma/gamma_dot kinematics): "
                     + ", ".join(real))
    return "\n".join(lines)
