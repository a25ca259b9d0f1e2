"""The thesis' published numbers and where its protocol stops a training run.

Below every layer that reads them: :func:`f16rl.learning.trainer.train` stops a run where the
protocol of ``f16rl paper`` does unless told otherwise, and the paper study (its protocol, tables
and reports, :mod:`f16rl.experiments.paper.results`) compares against the same numbers. The
numbers are ``data/paper_results.toml``; the stop rule's two settings (``budget_factor``,
``thesis_stop``) are the protocol's, ``data/paper_full.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass

from f16rl import settings as S
from f16rl.hierarchy import Strategy, layer_key

__all__ = ["ProtocolStop", "paper_results", "protocol_stop", "thesis_samples"]


def paper_results() -> dict:
    """The thesis' published numbers (data/paper_results.toml)."""
    return S.package_toml("data/paper_results.toml", "the thesis' numbers")


def thesis_samples(strategy: str, task: str) -> int:
    """The samples the thesis spent on one run of ``strategy`` on ``task``: Table 6 for the
    flat runs, Table 7's layer mean for the hierarchical ones (a hybrid strategy: its HRL
    counterpart's)."""
    paper = paper_results()
    st = Strategy(strategy).agent_strategy
    if st.flat:
        return int(paper["table6"][st.paper_key]["samples"])
    return int(paper["table7"][st.paper_key][layer_key(task)]["samples"])


@dataclass(frozen=True)
class ProtocolStop:
    """Where the thesis protocol stops a run that the 98 % rule (Eq. 11) has not stopped first."""

    samples: int
    kind: str  # "budget": budget_factor x the thesis' samples of the same run (a safety budget);
    #            "thesis_stop": the count the thesis itself stopped that run at (FRL25, Table 6)


def protocol_stop(strategy: str, task: str, budget_factor: float | None = None,
                  thesis_stop: tuple[str, ...] | None = None) -> ProtocolStop:
    """The protocol's last sample of a run of ``strategy`` on ``task``. ``budget_factor`` and
    ``thesis_stop`` default to the protocol's (data/paper_full.toml)."""
    if budget_factor is None or thesis_stop is None:
        full = S.package_toml("data/paper_full.toml", "paper settings")
        budget_factor = float(full["budget_factor"]) if budget_factor is None else budget_factor
        thesis_stop = tuple(full["thesis_stop"]) if thesis_stop is None else thesis_stop
    if strategy in thesis_stop:
        return ProtocolStop(thesis_samples(strategy, task), "thesis_stop")
    # at least one sample: a tiny factor still makes a run (that cannot converge), not an error
    return ProtocolStop(max(1, int(round(budget_factor * thesis_samples(strategy, task)))), "budget")
