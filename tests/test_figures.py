"""Figures a researcher puts in a paper (issue 24 item 5): every legend off the data, every
score axis with its unit, the 100 Hz elevator readable, the multi-seed report's figures, and
no report linking a figure that was not written."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from f16rl.experiments.envelope import report as ER
from f16rl.experiments.envelope import study as ES
from f16rl.experiments.paper import figures as F
from f16rl.experiments.paper.protocol import StageResult
from f16rl.recording import plot as RP


# -- what a figure looks like when it is saved --------------------------------------------

def _points(ax) -> np.ndarray:
    """Display coordinates of every data point drawn in ``ax`` and visible in it: the vertices
    of its lines, the points of its scatters, the corners of its bars."""
    pts = []
    for line in ax.get_lines():
        xy = np.asarray(line.get_xydata(), float)
        if xy.size:
            pts.append(line.get_transform().transform(xy))
    for coll in ax.collections:  # scatter points (a band's collection has one offset, at 0)
        off = np.asarray(coll.get_offsets(), float).reshape(-1, 2)
        if len(off) > 1 or np.any(off != 0):
            pts.append(coll.get_offset_transform().transform(off))
    for container in ax.containers:  # bars
        for patch in getattr(container, "patches", ()):
            b = patch.get_window_extent()
            pts.append(np.array([[b.x0, b.y0], [b.x1, b.y1], [b.x0, b.y1], [b.x1, b.y0]]))
    if not pts:
        return np.empty((0, 2))
    p = np.concatenate(pts)
    p = p[np.isfinite(p).all(axis=1)]
    box = ax.get_window_extent()
    inside = (p[:, 0] > box.x0) & (p[:, 0] < box.x1) & (p[:, 1] > box.y0) & (p[:, 1] < box.y1)
    return p[inside]


def _look(fig) -> dict:
    """What matters of a figure as drawn: its legends' boxes, every axes' data points (display
    coordinates), the y labels, the figure's box."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.axison]
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + list(fig.legends)
    return {"legends": [leg.get_window_extent(r) for leg in legends],
            "points": [_points(ax) for ax in axes],
            "ylabels": [ax.get_ylabel() for ax in axes],
            "figure": fig.bbox}


@pytest.fixture
def saved(monkeypatch):
    """Every figure the figure modules save, looked at just before it is written."""
    from f16rl import fileio

    seen = []
    real = fileio.save_figure

    def looking(fig, path, *args, **kwargs):
        seen.append(_look(fig))
        return real(fig, path, *args, **kwargs)

    for module, name in ((F, "_save"), (fileio, "save_figure")):
        monkeypatch.setattr(module, name, looking)
    from f16rl.experiments.pendulum import figures as PF

    monkeypatch.setattr(PF, "save_figure", looking)
    monkeypatch.setattr(ER, "save_figure", looking)
    return seen


def _assert_legends_off_the_data(look: dict) -> None:
    assert look["legends"], "a figure without a legend cannot show where its legend is"
    fig = look["figure"]
    for box in look["legends"]:
        # the legend is drawn: inside the figure (savefig would cut a legend beyond it)
        assert box.x0 >= fig.x0 - 1 and box.x1 <= fig.x1 + 1 and box.y0 >= fig.y0 - 1 and box.y1 <= fig.y1 + 1, box
        for pts in look["points"]:
            if len(pts):
                covered = ((pts[:, 0] >= box.x0) & (pts[:, 0] <= box.x1) & (pts[:, 1] >= box.y0)
                           & (pts[:, 1] <= box.y1))
                assert not covered.any(), f"legend {box} covers {int(covered.sum())} data points"


# -- stage results as a paper run persists them ---------------------------------------------

def _stage(strategy: str, task: str, run: int = 0, seed: int = 0, n: int = 60, bins: int = 25,
           actions: int = 25) -> StageResult:
    rng = np.random.default_rng(1000 * seed + run)
    samples = np.arange(1, n + 1) * 12_000 * (run + 1)
    score = -80 * np.exp(-np.arange(n) / 15) - 5 + rng.normal(0, 3, n)
    curve = tuple({"samples": int(s), "score": float(y), "convergence": float(rng.uniform()),
                   "exploration_pct": float(10 * np.exp(-i / 20)), "td_error_mean": float(rng.uniform(0, 50)),
                   "alpha_mean": 0.5, "alpha_min": 0.05, "eps_mean": 0.1, "eps_min": 0.01}
                  for i, (s, y) in enumerate(zip(samples, score)))
    best = int(np.argmax(score))
    return StageResult(f"{strategy}/{task}/run{run}", strategy, task, run, seed, float(score[best]),
                       int(samples[best]), int(samples[-1]), int(samples[-1]), n, True, 1.0, curve,
                       np.zeros(bins, np.int64), rng.integers(0, 1000, (bins, actions)))


LAYER_UNITS = {"q_delta_e": ("q", "deg/s", "10"), "gamma_q": ("gamma", "deg", "20"), "h_gamma": ("h", "m", "250")}


@pytest.mark.parametrize("task", list(LAYER_UNITS))
def test_layer_curves_legend_beside_the_data_and_score_with_its_unit(saved, tmp_path, task):
    by = {s: [_stage(s, task, run=k) for k in range(3)] for s in ("hrl", "hrl_options", "hybrid")}
    F.plot_layer_curves(by, tmp_path / "c.png", "Fig. 15")
    (look,) = saved
    _assert_legends_off_the_data(look)
    var, unit, domain = LAYER_UNITS[task]
    (label,) = look["ylabels"]
    assert f"|{var} error|" in label and f"% of {domain} {unit}" in label and "Eq. 10" in label, label
    assert (tmp_path / "c.png").is_file()


def test_flat_curve_and_visit_figures_keep_their_legends_off_the_data(saved, tmp_path):
    st = _stage("frl97711", "flat", n=400, bins=9 * 7 * 7, actions=11)
    F.plot_flat_curve(st, tmp_path / "f.png", "Fig. 13")
    F.plot_layer_visits({"HRL": _stage("hrl", "q_delta_e"), "HRL+options": _stage("hrl_options", "q_delta_e")},
                        np.linspace(-10, 10, 25), tmp_path / "v.png", "Fig. 6", "q_err bin centre [deg/s]")
    curve, visits = saved
    for look in (curve, visits):
        _assert_legends_off_the_data(look)
    assert "% of 250 m" in curve["ylabels"][0] and "|h error|" in curve["ylabels"][0]
    assert "[samples]" in visits["ylabels"][0]


def test_the_score_domain_is_the_learning_configs():
    from dataclasses import replace

    from f16rl.learning.config import load_config

    cfg = load_config(None)
    assert F.score_domain("q_delta_e", config=cfg) == cfg.discretisation["q"].domain == 10.0
    assert F.score_domain("flat", "frl25", cfg) == cfg.flat["frl25"]["h"].domain == 250.0
    disc = dict(cfg.discretisation)
    disc["gamma"] = replace(disc["gamma"], domain=15.0)
    assert F.score_domain("gamma_q", config=replace(cfg, discretisation=disc)) == 15.0
    assert "% of 15 deg" in F.score_label("gamma_q", 15.0)


def _seed_curves(seeds=(0, 1, 2)):
    return {(s, t): {seed: [_stage(s, t, run=k, seed=seed) for k in range(2)] for seed in seeds}
            for s in ("hrl", "hrl_options") for t in ("q_delta_e", "gamma_q", "h_gamma")} | {
        ("frl97711", "flat"): {seed: [_stage("frl97711", "flat", seed=seed)] for seed in seeds}}


def test_seed_curve_bands_are_the_mean_and_range_over_the_seeds():
    per_seed = {seed: [_stage("hrl", "q_delta_e", run=0, seed=seed)] for seed in range(4)}
    grid, mean, lo, hi, n = F.seed_curve_bands(per_seed)
    i = 10  # every seed has evaluated by then: interpolate each seed's own curve there
    own = []
    for runs in per_seed.values():
        c = runs[0].curve
        own.append(np.interp(grid[i], [p["samples"] for p in c], [p["score"] for p in c]))
    assert n[i] == 4
    assert mean[i] == pytest.approx(np.mean(own)) and lo[i] == pytest.approx(min(own))
    assert hi[i] == pytest.approx(max(own))


def test_multi_seed_figures_keep_their_legends_off_the_data_and_name_the_unit(saved, tmp_path):
    F.plot_seed_curves(_seed_curves(), tmp_path / "curves.png", "over seeds")
    rng = np.random.default_rng(0)
    scores = {plant: {lab: {ts: {s: float(-base * (1 + 0.2 * rng.uniform())) for s in range(5)}
                            for ts in ("tuning", "heldout")}
                      for lab, base in (("FRL97711", 150.0), ("HRL", 20.0), ("classical", 9.0))}
              for plant in ("linear", "jsbsim")}
    F.plot_seed_scores(scores, tmp_path / "scores.png", "validation")
    curves, dist = saved
    for look in (curves, dist):
        _assert_legends_off_the_data(look)
    assert [lab.split("% of ")[1] for lab in curves["ylabels"]] == ["10 deg/s", "20 deg", "250 m", "250 m"]
    assert all("% of 250 m" in lab for lab in dist["ylabels"])


# -- the episode plot's 100 Hz rows ---------------------------------------------------------------

def _bang_bang_episode(n: int = 12_000):
    """A three-layer validation episode whose elevator command switches between its limits at
    100 Hz, as a bang-bang q - delta_e table flies."""
    rng = np.random.default_rng(3)
    t = np.arange(n) * 0.01
    h_ref = np.where(t > 5, 200.0, 0.0)
    h = h_ref * (1 - np.exp(-np.maximum(t - 5, 0) / 10))
    gamma_ref = np.round(np.clip((h_ref - h) / 20, -20, 20))
    gamma = np.convolve(gamma_ref, np.ones(200) / 200, mode="same")
    q_ref = np.repeat(rng.choice([-10.0, -5.0, 0.0, 5.0, 10.0], n // 100 + 1), 100)[:n]
    cmd = rng.choice([-12.4, 12.4], n)
    de = np.convolve(cmd, np.ones(5) / 5, mode="same")
    q = q_ref + rng.normal(0, 2, n)
    series = {"t": t, "h": h, "gamma": gamma, "q": q, "delta_e": de, "h_ref": h_ref, "h_err": h_ref - h,
              "gamma_ref": gamma_ref, "gamma_err": gamma_ref - gamma, "q_ref": q_ref, "q_err": q_ref - q,
              "delta_e_cmd": cmd}
    ctx = SimpleNamespace(layers=("h_gamma", "gamma_q", "q_delta_e"), tracked=("h", "gamma", "q"), plant="linear")
    info = {"kind": "validation", "stage": "validation/linear/hrl", "return": -25.9, "extra": {"task": 6}}
    return SimpleNamespace(context=ctx, series=series, info=info, episode=4, replay_return=None)


def test_a_dense_100hz_series_is_drawn_as_block_mean_and_band():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = _bang_bang_episode()
    s = r.series
    assert RP.is_dense(s["delta_e_cmd"]) and not RP.is_dense(s["h"]) and not RP.is_dense(s["q_ref"])
    fig, ax = plt.subplots()
    block = RP.plot_dense(ax, s["t"], s["delta_e_cmd"], color="C2", label="delta_e command")
    (line,) = ax.get_lines()
    assert 0 < block <= 1.0 and len(line.get_xdata()) <= RP.N_BLOCKS  # no 12000-point zigzag
    assert RP.plot_dense(ax, s["t"], s["h"], color="C0", label="h") == 0.0  # a smooth series as it is
    assert len(ax.get_lines()[-1].get_xdata()) == s["t"].size
    plt.close(fig)
    a, b = RP.busiest_window(s["t"], s["delta_e_cmd"])
    assert b - a == pytest.approx(RP.ZOOM_S) and 0 <= a and b <= s["t"][-1] + 1e-9


def test_episode_plot_zooms_the_elevator_and_keeps_legends_off_the_data(saved, tmp_path):
    r = _bang_bang_episode()
    out = RP.plot_episode(r, tmp_path / "e.png")
    assert out.is_file()
    (look,) = saved
    _assert_legends_off_the_data(look)
    assert len(look["ylabels"]) == 3 * 4  # three layers and the zoom row
    zoom = look["points"][-1]  # the zoomed elevator: every 10 ms step of its window is drawn
    assert len(zoom) >= 2 * RP.ZOOM_S * 100 * 0.9
    assert all("[" in lab and "]" in lab for lab in look["ylabels"])


# -- the pendulum figures ------------------------------------------------------------------------------

def test_pendulum_learning_curves_keep_their_legend_off_the_data(saved, tmp_path):
    from f16rl.experiments.pendulum import figures as PF

    def run(k):
        return SimpleNamespace(curve=[SimpleNamespace(episodes=e, test_mean=-1500.0 + 10 * e + k * 30)
                                      for e in (10, 20, 30, 40)])

    def of(table, kind, n):
        return [run(k) for k in range(2)]

    res = SimpleNamespace(cfg=SimpleNamespace(torque_bins=4, sweep_torque_bins=(15, 4), episode_steps=200),
                          of=of, pd_returns=np.array([-230.0, -220.0]))
    PF.curves_figure(res, tmp_path / "lc.png")
    (look,) = saved
    _assert_legends_off_the_data(look)
    assert all("200 steps" in lab for lab in look["ylabels"])


# -- reports link only what exists ----------------------------------------------------------------------

def _links(md: str) -> list[str]:
    return [m.split("#")[0] for m in re.findall(r"\]\(([^)\s]+)\)", md) if "://" not in m]


def _assert_links_exist(report: Path) -> list[str]:
    links = _links(report.read_text())
    missing = [link for link in links if not (report.parent / link).exists()]
    assert not missing, f"{report} links missing files: {missing}"
    return links


def test_validate_without_a_sweep_links_no_missing_figure(tmp_path):
    """``--scales none`` (and a grid none of whose points trim) writes no sweep.png and no heat
    map: report.md must not link them."""
    settings = ES.EnvelopeSettings(altitudes_ft=(15000.0,), speeds_fps=(200.0,), scales=())
    res = ES.EnvelopeResult(settings, (3,), ("classical",), grid=[], sweep=[],
                            untrimmable=[{"altitude_ft": 15000.0, "speed_fps": 200.0, "reason": "cannot trim"}])
    assert ER.figure_names(res) == []
    doc = ER.write_outputs(tmp_path, res, {"run_id": "validate-x"}, None)
    assert not list(tmp_path.glob("*.png")) and not any(f.endswith(".png") for f in doc["files"])
    links = _assert_links_exist(tmp_path / ER.REPORT_FILE)
    assert ER.SWEEP_FIGURE not in links and "No amplitude sweep was flown (--scales none)." in \
        (tmp_path / ER.REPORT_FILE).read_text()


@pytest.fixture(scope="module")
def validate_no_sweep(tiny_paper_run, tmp_path_factory):
    from f16rl.cli import main

    out = tmp_path_factory.mktemp("validate")
    status = main(["validate", "--from", str(tiny_paper_run.run_dir), "--controllers", "classical",
                   "--altitudes-ft", "15000", "--speeds-fps", "500", "--scales", "none", "--tasks", "3",
                   "--out", str(out), "--no-log", "--no-progress"])
    assert status == 0
    (report,) = out.glob(f"*/{ER.REPORT_FILE}")
    return report


def test_validate_scales_none_report_has_no_link_to_a_missing_file(validate_no_sweep):
    links = _assert_links_exist(validate_no_sweep)
    assert ER.heatmap_name("classical") in links and ER.SWEEP_FIGURE not in links
    assert not (validate_no_sweep.parent / ER.SWEEP_FIGURE).exists()


def test_multi_seed_report_has_figures_and_every_link_exists(tiny_paper_run, tmp_path):
    """The multi-seed report of two seeds (the tiny run twice: the same seed folder) draws the
    learning curves over the seeds and the validation scores per seed, links them, and every
    link in it points to a file."""
    import os

    from f16rl.experiments.paper import multiseed_report as M

    d = tmp_path / "multi"
    d.mkdir()
    run = tiny_paper_run
    os.symlink(run.run_dir, d / run.run_id)
    report = M.write_multi_report(SimpleNamespace(run_dir=d, run_id="multi-test"), {7: run, 8: run})
    links = _assert_links_exist(report)
    for name in M.FIGURES:
        assert name in links and (d / name).stat().st_size > 0, name
