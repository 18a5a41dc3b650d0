"""Which of the paper's cases a config reproduces, and the paper's values of that case."""

from __future__ import annotations

import math

from ersim.observables import FLOW_CURVE_NAMES
from ersim.paper.cases import paper_cases


def cell_name(cell_aspect: float) -> str | None:
    """The paper's name of a cell of aspect L_x / L_y: "square" (1), "rect_2x1" (2), else None."""
    if math.isclose(cell_aspect, 1.0):
        return "square"
    if math.isclose(cell_aspect, 2.0):
        return "rect_2x1"
    return None


def paper_points(base_config: dict, near_field: bool, names=FLOW_CURVE_NAMES) -> list[dict] | None:
    """The paper's values (Tables II, IV) of the case that a config of a Mason sweep reproduces, or None.

    A config matches when it is one of the paper's systems (N = 25 or 49 in a square cell, or 50 in the
    2:1 cell; phi_A = 0.4, eps_p/eps = 4, sheets 16 a apart, sheared) and ``near_field`` is the setting of
    the plotted runs; its own Ma is not compared. Returns one dict per finite Ma of that case with any of
    ``names`` printed: {"mason": Ma, name: {"mean", "ci95"}} (ci95 None where not printed).
    """
    cell = cell_name(float(base_config.get("cell_aspect", 1.0)))
    same_system = (
        cell is not None
        and math.isclose(float(base_config.get("area_fraction", 0.0)), 0.4)
        and math.isclose(float(base_config.get("eps_ratio", 0.0)), 4.0)
        and math.isclose(float(base_config.get("sheet_spacing", 0.0)), 16.0)
        and base_config.get("shear", True)
    )
    if not same_system:
        return None
    points = [
        {
            "mason": case.mason,
            **{
                name: {"mean": case.paper[name][0], "ci95": case.paper[name][1]} for name in names if name in case.paper
            },
        }
        for case in paper_cases()
        if case.n == int(base_config.get("n_particles", 0))
        and case.cell == cell
        and case.near_field == near_field
        and math.isfinite(case.mason)
        and any(n in case.paper for n in names)
    ]
    return points or None
