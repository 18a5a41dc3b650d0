"""Geometry: periodic (sheared) lattices, pair search, validation, initial configurations."""

from .configurations import RANDOM_START_MAX_AREA_FRACTION, random_monolayer, start_problems
from .lattice import (
    PairList,
    cell_volume,
    check_no_overlap,
    fractional,
    minimum_gap,
    monolayer_cell,
    monolayer_lattice,
    pairs_within,
    perpendicular_widths,
    reciprocal_lattice,
    sheared_lattice,
    validate_lattice,
    validate_positions,
    wrap_positions,
)

__all__ = [
    "RANDOM_START_MAX_AREA_FRACTION",
    "PairList",
    "cell_volume",
    "check_no_overlap",
    "fractional",
    "minimum_gap",
    "monolayer_cell",
    "monolayer_lattice",
    "pairs_within",
    "perpendicular_widths",
    "random_monolayer",
    "reciprocal_lattice",
    "sheared_lattice",
    "start_problems",
    "validate_lattice",
    "validate_positions",
    "wrap_positions",
]
