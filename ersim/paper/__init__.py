"""The paper's cases (Bonnecaze & Brady 1992, Tables II-IV), its printed numbers and matching a config to them.

Used by ``ersim reproduce`` to rerun the cases and by the service to overlay the paper's values on a
sweep's figures; the numbers themselves ship as CSV files in :mod:`ersim.data`.
"""

from ersim.paper.cases import PaperCase, cases_by_name, paper_cases, select_cases
from ersim.paper.matching import cell_name, paper_points
from ersim.paper.tables import read_table

__all__ = [
    "PaperCase",
    "cases_by_name",
    "cell_name",
    "paper_cases",
    "paper_points",
    "read_table",
    "select_cases",
]
