"""Electrostatics: Ewald dipole potential matrix, two-sphere near field, energy, forces, virial."""

from .dielectric import beta_from_eps_ratio
from .evaluate import ElectrostaticResult, evaluate
from .ewald import EwaldParameters, dipole_potential_matrix, dipole_propagator, ewald_parameters, far_field_forces
from .two_sphere import pair_dipole_response, pair_dipole_response_far_field, two_sphere_force_functions

__all__ = [
    "ElectrostaticResult",
    "EwaldParameters",
    "beta_from_eps_ratio",
    "dipole_potential_matrix",
    "dipole_propagator",
    "evaluate",
    "ewald_parameters",
    "far_field_forces",
    "pair_dipole_response",
    "pair_dipole_response_far_field",
    "two_sphere_force_functions",
]
