"""The paper's tables as shipped in :mod:`ersim.data`: Table I (two-sphere forces), Tables II/III
(viscosities with their 95% half-widths) and Table IV (normal stress differences)."""

from __future__ import annotations

import csv
from importlib import resources

TABLE_I = "table1_two_sphere_forces.csv"
TABLE_II = "table2_viscosities.csv"
TABLE_IV = "table4_normal_stress.csv"


def read_table(name: str) -> list[dict[str, str]]:
    """The rows of the CSV file ``name`` of ersim.data as dicts of strings (``#`` comment lines skipped)."""
    text = resources.files("ersim.data").joinpath(name).read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith("#")]
    return list(csv.DictReader(rows))
