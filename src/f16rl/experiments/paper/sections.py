"""What both paper reports say besides their tables: the protocol the numbers come from and
the thesis' conclusions checked.

The one-seed report (:mod:`.report`) and the report over seeds (:mod:`.multiseed_report`)
open with the same lines (:func:`protocol_lines`: the stop rule, the time-scales) and the same
section of the thesis' claims (:func:`claims_section`, on the per-seed tables of
:func:`.tables.seed_tables`: one seed, or many); both import them from here.
"""

from __future__ import annotations

from f16rl.experiments.paper.claims import METHOD, claims_table
from f16rl.experiments.paper.tables import md_table

__all__ = ["aircraft_lines", "claims_section", "protocol_lines", "timescale_line"]


def protocol_lines(settings, config, stages=(), model=None) -> list[str]:
    """The report's first lines: whether runs stopped by the thesis' 98 % rule (and how many
    converged) or by caps that end them early; the time-scales beside the thesis'."""
    stages = list(stages)
    conv = sum(bool(st.converged) for st in stages)
    capped = settings.capped()
    if capped:
        caps = ", ".join(f"{s} {n / 1e6:.4g} M" for s, n in capped.items())
        out = [f"**Capped run, not the thesis protocol**: these settings (`{settings.name}`) end runs early at fixed "
               f"sample counts ({caps} samples per run), so those strategies' sample counts measure the caps, not the "
               "98 % rule of Eq. 11."]
    elif settings.budget_factor <= 0 and config.training.max_samples == 0:
        out = ["**Not the thesis protocol's settings**: these settings set no safety budget; runs stop by the 98 % "
               "rule or where the thesis protocol stops them (the learning config's training.max_samples = 0: "
               "data/paper_full.toml's budget)."]
    elif settings.budget_factor <= 0:
        out = [f"**Not the thesis protocol**: runs stop by the 98 % rule or at the learning config's "
               f"training.max_samples ({config.training.max_samples / 1e6:.4g} M samples), whichever comes first."]
    else:
        stop = ", ".join(f"{s} at the thesis' {settings.stop(s, 'flat', config).samples / 1e6:.4g} M"
                         for s in settings.thesis_stop if s in settings.strategies)
        out = [f"Thesis protocol: every run stops by the 98 % rule of Eq. 11; a run that does not converge stops at a "
               f"safety budget of {settings.budget_factor:g} x the thesis' samples of the same run"
               + (f" ({stop}, as the thesis stopped it)" if stop else "")
               + " and is labelled \"not converged\": its numbers are where it was stopped, not a result of the "
               "method."]
    if stages:
        out[-1] += f" Runs converged: {conv} of {len(stages)}."
    out.append(timescale_line(config, model))
    return out


def timescale_line(config, model=None) -> str:
    """The time-scales used (and where from) beside the thesis' Table 5 values (``model``: the
    run's aircraft's linear model; None: the committed JSBSim trim's)."""
    from f16rl.aircraft.modes import THESIS_TIMESCALES_S
    from f16rl.learning.config import derived_timescales

    order = ("q_delta_e", "gamma_q", "h_gamma", "flat")
    used = config.timescales_s(model)

    def fmt(d):
        return " / ".join(f"{d[t]:.2f}" for t in order)

    if config.timescales == "aircraft":
        src = "setting `aircraft`: the thesis' rule 1.5/omega_n on this aircraft's short period and phugoid"
        other = f"the thesis' (its aircraft, Table 5) {fmt(THESIS_TIMESCALES_S)} s"
    else:
        src = "setting `thesis`: the config's Table 5 numbers"
        try:
            other = f"this aircraft's by the thesis' rule would be {fmt(derived_timescales(model))} s"
        except Exception as exc:  # noqa: BLE001 - the report is still written without the trim
            other = f"this aircraft's not derivable ({exc})"
    return (f"Time-scales q - delta_e / gamma - q / h - gamma / flat ({src}): {fmt(used)} s; {other}. They set the "
            "training signals' hold (2 x) and the evaluation signals' length (10 x).")


def claims_section(per_seed: dict, n_seeds: int) -> list[str]:
    """The thesis' conclusions checked (f16rl.experiments.paper.claims) as a report section."""
    h, rows = claims_table(per_seed)
    basis = (f"{n_seeds} seeds, {METHOD}" if n_seeds > 1 else
             "one seed: no interval, so no claim is decidable; the seed's own numbers are shown")
    return ["The thesis' conclusions (sections VI-VII) against ours, tested on " + basis + " (f16rl.experiments."
            "paper.claims). Every verdict is one of: reproduced, contradicted, not decidable with these seeds, holds "
            "by construction. Samples are the thesis' count (agent decisions); tracking errors are Table 8 averages "
            "(Eq. 10).", "", md_table(h, rows)]


def aircraft_lines(run) -> list[str]:
    """The report's line naming the aircraft, for a run on the thesis's aircraft (JSBSim's runs: none,
    their reports read as they always did)."""
    if not run.on_thesis_aircraft:
        return []
    return [f"Aircraft: **{run.aircraft}**, the thesis's own Stevens & Lewis F-16 (its committed trim, linear model "
            "and classical design; docs/stevens-lewis-f16.md), not JSBSim's."]
