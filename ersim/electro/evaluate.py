"""Induced dipoles, energy, forces and virial of N equal dielectric spheres in a uniform field (paper Section III).

Units (docs/model.md, "Units"): lengths a; dipoles 4 pi eps a^3 beta E (an isolated sphere has dipole e, the unit
field direction); energy 4 pi eps a^3 beta E^2; forces 12 pi eps a^2 (beta E)^2; virial
12 pi eps a^3 (beta E)^2. In these units F = -(1/(3 beta)) dW/dx.

Far field: S_far = M^-1 . e with M = I - beta T the Ewald-summed dipole potential matrix (paper Eq. 26,
ersim.electro.ewald). Near field (paper Eq. 24 at the dipole level, docs/model.md "Electrostatics"): every pair
(images included) closer than s_off = NEAR_FIELD_CUTOFF adds to both of its spheres

    Delta S = H(s) [Delta p_par(s) d d + Delta p_perp(s) (I - d d)] . e,     Delta p = p_exact - p_far,

with p_exact the exact two-sphere dipole response (C_2B, ersim.electro.two_sphere.pair_dipole_response) and
p_far the same pair's dipole-level response (C_2B_inf, pair_dipole_response_far_field), d the unit vector of
the pair and H a C^2 switch (1 below NEAR_FIELD_TAPER_START, quintic smoothstep to 0 at NEAR_FIELD_CUTOFF)
so that dipoles, energy and forces are smooth. The energy is W = -1/2 sum_a S_a . e (paper Eq. 16 for the
cell); far-field forces are paper Eq. 30 with the many-body dipoles, near-field forces the exact derivative
of the pair energies w = -(Delta p_par c^2 + Delta p_perp (1 - c^2)) H, c = d . e. The virial is
-sum over pairs and images of r F, for the periodic far field the Ewald strain derivative of W (reciprocal
part included); its yx component gives eta_xF (paper Eq. 36c).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ersim.geometry import check_pair_separations, pairs_within, validate_lattice, validate_positions
from ersim.runtime import single_threaded_blas

from . import _ewald_kernels as _k
from . import two_sphere
from .dielectric import beta_from_eps_ratio
from .ewald import DEFAULT_ACCURACY, EwaldParameters, ewald_parameters, ewald_workspace

#: Pair corrections are applied in full below this centre distance [a] ... The correction decays as s^-8
#: (induced quadrupoles): Delta p_par(10) = 2.5e-8, 5.4e-8, 8.0e-8 and Delta p_par(12) = 5.8e-9, 1.2e-8, 1.9e-8
#: for eps_p/eps = 4, 10, 40, so the switch alters the dipoles by less than 1e-7 of the isolated dipole.
NEAR_FIELD_TAPER_START = 10.0
#: ... and switched off smoothly between NEAR_FIELD_TAPER_START and this distance [a].
NEAR_FIELD_CUTOFF = 12.0


@dataclass(frozen=True)
class ElectrostaticResult:
    """Output of evaluate(); all arrays are in the module's units.

    dipoles (N, 3); energy (float, the whole cell); forces (N, 3); pair_forces (N, N, 3): force on a due to
    b and all of b's images, antisymmetric, rows summing to ``forces``; virial (3, 3) = -sum x F;
    beta; field: the unit field direction; near_field: whether pair corrections were added;
    ewald: the EwaldParameters used (None when unbounded); n_near_pairs: pairs inside the near-field cutoff.
    """

    dipoles: np.ndarray
    energy: float
    forces: np.ndarray
    pair_forces: np.ndarray
    virial: np.ndarray
    beta: float
    field: np.ndarray
    near_field: bool
    ewald: EwaldParameters | None
    n_near_pairs: int


def _validated_field(field: npt.ArrayLike) -> np.ndarray:
    """Unit vector along ``field`` (any non-zero finite 3-vector)."""
    arr = np.asarray(field, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"field must be a 3-vector (the field direction), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"field contains NaN or infinite entries: {arr.tolist()}")
    norm = float(np.linalg.norm(arr))
    if norm == 0.0:
        raise ValueError("field is the zero vector; give the direction of the applied field")
    return arr / norm


def _is_unit_ratio(eps_ratio: float) -> bool:
    """True if eps_ratio converts to the float 1.0 (unpolarised spheres)."""
    try:
        return float(eps_ratio) == 1.0
    except (TypeError, ValueError):
        return False


def _switch(s: np.ndarray, start: float, stop: float) -> tuple[np.ndarray, np.ndarray]:
    """C^2 switch H(s) = 1 - 10 t^3 + 15 t^4 - 6 t^5, t = (s - start)/(stop - start) clipped to [0, 1]; and dH/ds."""
    width = stop - start
    t = np.clip((s - start) / width, 0.0, 1.0)
    h = 1.0 - t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    dh = -30.0 * t * t * (1.0 - t) ** 2 / width
    return h, dh


#: A pair correction: (s (P,), eps_ratio) -> (dp_par, dp_perp, d dp_par/ds, d dp_perp/ds), each (P,).
PairCorrection = Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def pair_dipole_correction(s: np.ndarray, eps_ratio: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Near-field correction C_2B - C_2B_inf of an equal pair: exact minus dipole-level response.

    ``s`` (P,) centre distances r/a >= 2. Returns (dp_par, dp_perp, d dp_par/ds, d dp_perp/ds), each (P,), in
    units of the isolated dipole (per sphere), from ersim.electro.two_sphere (engineer C).
    """
    exact = two_sphere.pair_dipole_response(s, eps_ratio)
    far = two_sphere.pair_dipole_response_far_field(s, eps_ratio)
    dp_par, dp_perp, ddp_par, ddp_perp = (np.asarray(x, dtype=np.float64) - y for x, y in zip(exact, far))
    return dp_par, dp_perp, ddp_par, ddp_perp


def _solve_symmetric(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve M x = rhs for the symmetric potential matrix: Cholesky, or LDL^T if M is not positive definite."""
    with single_threaded_blas(matrix.shape[0]):
        try:
            factor = scipy.linalg.cho_factor(matrix, check_finite=False)
            return scipy.linalg.cho_solve(factor, rhs, check_finite=False)
        except scipy.linalg.LinAlgError:
            pass
        try:
            return scipy.linalg.solve(matrix, rhs, assume_a="sym", check_finite=False)
        except (np.linalg.LinAlgError, scipy.linalg.LinAlgError) as exc:
            raise ValueError(f"the dipole potential matrix is singular for this configuration ({exc})") from None


def evaluate(
    positions: npt.ArrayLike,
    lattice: npt.ArrayLike | None,
    eps_ratio: float,
    field: npt.ArrayLike = (0.0, 1.0, 0.0),
    near_field: bool = True,
    *,
    allow_unpolarised: bool = False,
    ewald_accuracy: float = DEFAULT_ACCURACY,
    ewald_alpha: float | None = None,
) -> ElectrostaticResult:
    """Induced dipoles, energy, forces, pair forces and virial of N equal spheres (module docstring).

    positions: (N, 3) sphere centres [a]; lattice: (3, 3) rows = lattice vectors [a] or None (unbounded),
    as in ersim.hydro.solve; eps_ratio: eps_p/eps > 0, != 1 (beta < 0 allowed); field: direction of the
    applied field (normalised here); near_field: add the exact two-sphere corrections.
    allow_unpolarised: for eps_ratio = 1 return zero dipoles/energy/forces/virial instead of raising;
    ewald_accuracy: relative accuracy of the Ewald sums; ewald_alpha: fix the splitting parameter [1/a].
    Returns an ElectrostaticResult. Raises ValueError naming the problem for bad input (eps_ratio not a
    finite number > 0, or 1 without allow_unpolarised; zero or non-finite field), overlapping spheres
    (images included) or a singular lattice; with near-field pairs present, eps_ratio must lie in the range
    of the exact two-sphere table (ersim.electro.two_sphere.EPS_RATIO_MIN .. EPS_RATIO_MAX).
    """
    return _evaluate(
        positions,
        lattice,
        eps_ratio,
        field,
        near_field,
        allow_unpolarised=allow_unpolarised,
        ewald_accuracy=ewald_accuracy,
        ewald_alpha=ewald_alpha,
        correction=pair_dipole_correction,
    )


def _evaluate(
    positions: npt.ArrayLike,
    lattice: npt.ArrayLike | None,
    eps_ratio: float,
    field: npt.ArrayLike,
    near_field: bool,
    *,
    allow_unpolarised: bool,
    ewald_accuracy: float,
    ewald_alpha: float | None,
    correction: PairCorrection,
    taper: tuple[float, float] = (NEAR_FIELD_TAPER_START, NEAR_FIELD_CUTOFF),
) -> ElectrostaticResult:
    """evaluate() with the pair-correction function ``correction(s, eps_ratio) -> (dp_par, dp_perp, d/ds ...)``.

    ``correction`` is pair_dipole_correction in production; tests pass analytic stand-ins. ``taper`` is
    (start, cutoff) of the near-field switch [a].
    """
    positions = validate_positions(positions)
    lattice = validate_lattice(lattice)
    unit_field = _validated_field(field)
    n = positions.shape[0]
    if _is_unit_ratio(eps_ratio):
        if not allow_unpolarised:
            raise ValueError(
                "eps_ratio = 1: the particles have the permittivity of the fluid (beta = 0), so they are not "
                "polarised and feel no electrostatic force; pass allow_unpolarised=True to get zeros"
            )
        zero = np.zeros((n, 3))
        return ElectrostaticResult(
            zero, 0.0, zero.copy(), np.zeros((n, n, 3)), np.zeros((3, 3)), 0.0, unit_field, bool(near_field), None, 0
        )
    beta = beta_from_eps_ratio(eps_ratio)
    eps_ratio = float(eps_ratio)
    taper_start, cutoff = float(taper[0]), float(taper[1])
    if not (2.0 <= taper_start < cutoff):
        raise ValueError(f"near-field taper must satisfy 2 <= start < cutoff, got {taper}")

    pairs = pairs_within(positions, lattice, cutoff if near_field else 2.0)
    check_pair_separations(pairs)
    pair_i, pair_j, pair_r, pair_s = pairs.i, pairs.j, pairs.r, pairs.distance

    params = None
    if lattice is not None:
        params = ewald_parameters(lattice, n, ewald_accuracy, ewald_alpha)
    workspace = ewald_workspace(positions, lattice, params)
    matrix = workspace.propagator()
    matrix *= -beta
    matrix[np.diag_indices(3 * n)] += 1.0
    rhs = np.tile(unit_field, n)
    dipoles = _solve_symmetric(matrix, rhs).reshape(n, 3)
    pair_forces, virial = workspace.far_field_forces(dipoles)

    n_near = 0
    if near_field and pair_s.size:  # the search above found exactly the pairs inside the cutoff
        n_near = int(pair_s.size)
        dp_par, dp_perp, ddp_par, ddp_perp = (np.asarray(x, dtype=np.float64) for x in correction(pair_s, eps_ratio))
        h, dh = _switch(pair_s, taper_start, cutoff)
        delta, nf_pair_forces, nf_virial = _k.near_field_kernel(
            pair_i,
            pair_j,
            pair_r,
            dp_par * h,
            dp_perp * h,
            ddp_par * h + dp_par * dh,
            ddp_perp * h + dp_perp * dh,
            unit_field,
            1.0 / (3.0 * beta),
            n,
        )
        dipoles = dipoles + delta
        pair_forces += nf_pair_forces
        virial += nf_virial
    energy = -0.5 * float(np.sum(dipoles @ unit_field))
    forces = pair_forces.sum(axis=1)
    return ElectrostaticResult(
        dipoles=dipoles,
        energy=energy,
        forces=forces,
        pair_forces=pair_forces,
        virial=virial,
        beta=beta,
        field=unit_field,
        near_field=bool(near_field),
        ewald=params,
        n_near_pairs=n_near,
    )
