"""Periodic lattices, the sheared (Lees-Edwards) cell and validation of particle positions.

Conventions shared by every engine of ersim:

* lengths are in units of the sphere radius a;
* ``positions`` is an (N, 3) float array of sphere centres;
* ``lattice`` is a (3, 3) array whose *rows* are the lattice vectors a_1, a_2, a_3,
  or ``None`` for an unbounded fluid;
* a lattice must be right-handed (det > 0) and non-singular.

The sheared monolayer cell of the paper (docs/model.md, "Sheared cell") has rows
(L_x, 0, 0), (gamma L_y, L_y, 0), (0, 0, h) with strain gamma and sheet spacing h.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

#: Relative tolerance below which a lattice is considered singular (|det| / prod |a_i|).
_SINGULAR_TOL = 1e-10


def validate_positions(positions, name: str = "positions") -> np.ndarray:
    """Return ``positions`` as a C-contiguous (N, 3) float64 array.

    Raises ValueError for a wrong shape, an empty array or non-finite entries
    (naming the offending particles).
    """
    arr = np.asarray(positions, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got {arr.shape}")
    if arr.shape[0] < 1:
        raise ValueError(f"{name} must contain at least one particle")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any():
        idx = np.flatnonzero(bad)
        raise ValueError(f"{name} contain NaN or infinite entries for particles {idx[:10].tolist()}")
    return np.ascontiguousarray(arr)


def validate_lattice(lattice) -> np.ndarray | None:
    """Return ``lattice`` as a (3, 3) float64 array (rows = lattice vectors), or None.

    Raises ValueError for a wrong shape, non-finite entries, a singular or a
    left-handed lattice.
    """
    if lattice is None:
        return None
    arr = np.asarray(lattice, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ValueError(f"lattice must be a (3, 3) array of row lattice vectors or None, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("lattice contains NaN or infinite entries")
    det = float(np.linalg.det(arr))
    scale = float(np.prod(np.linalg.norm(arr, axis=1)))
    if scale == 0.0 or abs(det) <= _SINGULAR_TOL * scale:
        raise ValueError(f"lattice is singular (det = {det:.3g}); its rows must be three independent vectors")
    if det < 0.0:
        raise ValueError(f"lattice is left-handed (det = {det:.3g}); order its rows as a right-handed set")
    return np.ascontiguousarray(arr)


def cell_volume(lattice: np.ndarray) -> float:
    """Volume of the periodic cell, |det(lattice)| [a^3]."""
    return float(abs(np.linalg.det(lattice)))


def reciprocal_lattice(lattice: np.ndarray) -> np.ndarray:
    """Rows b_j with a_i . b_j = 2 pi delta_ij [1/a]."""
    return 2.0 * np.pi * np.linalg.inv(lattice).T


def perpendicular_widths(lattice: np.ndarray) -> np.ndarray:
    """Distances between opposite faces of the cell, 2 pi / |b_j| [a]."""
    return 2.0 * np.pi / np.linalg.norm(reciprocal_lattice(lattice), axis=1)


def sheared_lattice(lx: float, ly: float, lz: float, strain: float = 0.0) -> np.ndarray:
    """Lattice of the cell sheared by simple shear u = gamma_dot y e_x (Lees-Edwards).

    Rows (lx, 0, 0), (strain ly, ly, 0), (0, 0, lz) [a]. ``strain`` is the
    accumulated strain gamma (callers reset it modulo lx/ly).
    """
    return np.array([[lx, 0.0, 0.0], [strain * ly, ly, 0.0], [0.0, 0.0, lz]], dtype=np.float64)


def monolayer_cell(n_particles: int, area_fraction: float, aspect: float = 1.0) -> tuple[float, float]:
    """In-plane cell sides (L_x, L_y) [a] for N spheres at area fraction phi_A = N pi / (L_x L_y).

    ``aspect`` is L_x / L_y (1: square cell; 2: the paper's 2:1 box).
    """
    if n_particles < 1:
        raise ValueError(f"n_particles must be >= 1, got {n_particles}")
    if not (0.0 < area_fraction < 1.0):
        raise ValueError(f"area_fraction must lie in (0, 1), got {area_fraction}")
    if not aspect > 0.0:
        raise ValueError(f"aspect must be > 0, got {aspect}")
    area = n_particles * np.pi / area_fraction
    ly = float(np.sqrt(area / aspect))
    return aspect * ly, ly


def monolayer_lattice(
    n_particles: int,
    area_fraction: float,
    aspect: float = 1.0,
    sheet_spacing: float = 16.0,
    strain: float = 0.0,
) -> np.ndarray:
    """Lattice of the paper's monolayer: the sheet replicated in z every ``sheet_spacing`` radii."""
    lx, ly = monolayer_cell(n_particles, area_fraction, aspect)
    return sheared_lattice(lx, ly, sheet_spacing, strain)


def fractional(positions: np.ndarray, lattice: np.ndarray) -> np.ndarray:
    """Fractional coordinates f with x = f @ lattice."""
    return positions @ np.linalg.inv(lattice)


def wrap_positions(positions: np.ndarray, lattice: np.ndarray | None) -> np.ndarray:
    """Map positions into the primary cell (fractional coordinates in [0, 1))."""
    if lattice is None:
        return np.array(positions, dtype=np.float64)
    # subtract whole lattice vectors only, so positions already inside are returned unchanged (bit for bit)
    shift = np.floor(fractional(positions, lattice))
    return np.asarray(positions, dtype=np.float64) - shift @ lattice


@dataclass(frozen=True)
class PairList:
    """Pairs (i < j, or i == j with a non-zero image) whose image separation is below a cutoff.

    ``i``, ``j``: (P,) particle indices; ``r``: (P, 3) vectors x_j + n - x_i [a];
    ``distance``: (P,) their lengths [a]. Each unordered pair-and-image appears once.
    """

    i: np.ndarray
    j: np.ndarray
    r: np.ndarray
    distance: np.ndarray


def _image_shifts(lattice: np.ndarray, cutoff: float, wrapped: bool) -> np.ndarray:
    """Integer shifts n covering every image closer than ``cutoff``.

    A separation wrapped into the cell has fractional coordinates f in [-1/2, 1/2]; the image f + n is at
    least |f_j + n_j| w_j away (w_j the cell widths), so |n_j| < cutoff / w_j + 1/2 suffices
    (|n_j| < cutoff / w_j for a particle's own images, f = 0).
    """
    widths = perpendicular_widths(lattice)
    reach = np.floor(cutoff / widths + (0.5 if wrapped else 0.0)).astype(int)
    ranges = [range(-k, k + 1) for k in reach]
    return np.array(list(itertools.product(*ranges)), dtype=np.float64)


def pairs_within(positions: np.ndarray, lattice: np.ndarray | None, cutoff: float) -> PairList:
    """All pair separations (including periodic images) shorter than ``cutoff`` [a]."""
    n = positions.shape[0]
    iu, ju = np.triu_indices(n, k=1)
    r0 = positions[ju] - positions[iu]
    if lattice is None:
        d = np.linalg.norm(r0, axis=1)
        keep = d < cutoff
        return PairList(iu[keep], ju[keep], r0[keep], d[keep])
    # distinct particles: wrap the separation into the cell, then scan the images that can be in reach
    f = r0 @ np.linalg.inv(lattice)
    r0 = (f - np.round(f)) @ lattice
    shifts = _image_shifts(lattice, cutoff, wrapped=True) @ lattice
    r = r0[:, None, :] + shifts[None, :, :]
    d = np.linalg.norm(r, axis=2)
    pair_idx, shift_idx = np.nonzero(d < cutoff)
    out_i, out_j, out_r = [iu[pair_idx]], [ju[pair_idx]], [r[pair_idx, shift_idx]]
    # a particle and its own images (each +-n pair once: keep the shift whose first non-zero entry is > 0)
    for shift_int in _image_shifts(lattice, cutoff, wrapped=False):
        nz = np.flatnonzero(shift_int)
        if nz.size == 0 or shift_int[nz[0]] < 0:
            continue
        shift = shift_int @ lattice
        if np.linalg.norm(shift) < cutoff:
            idx = np.arange(n)
            out_i.append(idx)
            out_j.append(idx)
            out_r.append(np.broadcast_to(shift, (n, 3)).copy())
    i = np.concatenate(out_i)
    j = np.concatenate(out_j)
    r_all = np.concatenate(out_r).reshape(-1, 3)
    return PairList(i, j, r_all, np.linalg.norm(r_all, axis=1))


def check_no_overlap(positions: np.ndarray, lattice: np.ndarray | None, contact: float = 2.0) -> None:
    """Raise ValueError naming the overlapping pairs (centre distance < ``contact`` [a]).

    Periodic images count: a sphere may not overlap an image of itself (cell too small).
    """
    pairs = pairs_within(positions, lattice, contact)
    if pairs.i.size == 0:
        return
    order = np.argsort(pairs.distance)
    worst = [
        f"{int(pairs.i[k])} and {int(pairs.j[k])} (centre distance {pairs.distance[k]:.6g}, "
        f"overlap {contact - pairs.distance[k]:.3g})"
        for k in order[:5]
    ]
    more = f" and {order.size - 5} more" if order.size > 5 else ""
    raise ValueError(f"spheres overlap: {'; '.join(worst)}{more}")


def minimum_gap(positions: np.ndarray, lattice: np.ndarray | None) -> float:
    """Smallest surface-to-surface gap r/a - 2 over all pairs and images (inf for a lone sphere)."""
    cutoff = 4.0
    while True:
        pairs = pairs_within(positions, lattice, cutoff)
        if pairs.i.size:
            return float(pairs.distance.min() - 2.0)
        if lattice is None and positions.shape[0] < 2:
            return float("inf")
        if lattice is not None and cutoff > 2.0 * perpendicular_widths(lattice).max():
            return float("inf")
        if lattice is None and cutoff > 1e6:
            return float("inf")
        cutoff *= 2.0
