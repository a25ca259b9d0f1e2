"""The thesis' published numbers (:mod:`f16rl.thesis`, re-exported) and the names the paper's modules share.

The bottom of the paper package: the protocol (a run's safety budget is a multiple of the
thesis' samples of the same run), the tables (ours beside the thesis') and the reports read
the numbers here, and nothing here imports them, so their dependencies point one way:
``results <- tables <- claims <- sections <- report, multiseed_report <- protocol <- seeds``.
"""

from __future__ import annotations

from f16rl.thesis import paper_results, thesis_samples

__all__ = ["TWIN_DIR", "paper_results", "thesis_samples"]

#: the folder, inside a run trained on a nonlinear plant, of its linear-trained twin
#: (protocol.twin_run; the report's trained-on x flown-on section names it)
TWIN_DIR = "trained-linear"
