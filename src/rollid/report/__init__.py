"""Figures (the paper's Figs. 4-8) and a self-contained HTML report of an identification.

Depends on the core (``model``, ``record``, ``result``); the core never imports it.
"""

from .figures import FIGURE_KEYS, figures
from .frf import FrequencyResponseEstimate, estimate_frf
from .html import PAPER_ERROR_WINDOW, PAPER_FIGURES, render_html, report_files, write_report

__all__ = [
    "FIGURE_KEYS",
    "PAPER_ERROR_WINDOW",
    "PAPER_FIGURES",
    "FrequencyResponseEstimate",
    "estimate_frf",
    "figures",
    "render_html",
    "report_files",
    "write_report",
]
