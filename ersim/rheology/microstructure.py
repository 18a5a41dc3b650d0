"""Near-contact microstructure of the monolayer: coordination, gaps and the fabric of touching pairs.

The rheology of the ER monolayer is carried by pairs near contact: lubrication between them gives the
hydrodynamic stress, and the field's attraction along them the virial. For the pairs with surface gap
xi = r/a - 2 below ``contact_gap`` this module reports, per frame,

* ``coordination``: 2 P / N, the mean number of near-contact neighbours of a sphere;
* ``fabric_xx``, ``fabric_yy``, ``fabric_xy``: the fabric tensor <n n> over those pairs (n = r / |r|,
  in-plane; fabric_xx + fabric_yy = 1). fabric_yy > 1/2: pairs lean to the field direction y;
* ``compressional_fraction``: the fraction of pairs with n_x n_y < 0, the compressional quadrant of the
  shear u = gamma_dot y e_x (n . E_inf . n = gamma_dot n_x n_y). A force-free pair held near contact in
  the compressional quadrant with n_y^2 > n_x^2 gives a positive first normal stress difference through its
  lubrication stresslet; one in the extensional quadrant a negative one (paper Sec. IV D);
* ``log10_gap``: the mean of log10 xi over those pairs (the gaps span many decades at small Ma).

:func:`contact_clusters` groups the spheres into clusters linked by those pairs (chains, bands, networks)
and finds which clusters percolate: a cluster that, followed bond by bond, reaches an image of one of its
own spheres winds around the periodic cell along that lattice vector (paper Sec. IV C: percolating chains
spanning the cell carry the hydrodynamic stress at small Ma). Per frame:

* ``clusters``: the number of clusters with at least one near-contact bond (two or more spheres, or one
  sphere touching its own image in a cell only one diameter across);
* ``largest_cluster``: the number of spheres in the largest one;
* ``spanning``: 1 when a cluster winds around the cell along the field direction (the second lattice
  vector, (gamma L_y, L_y, 0)), the analogue of a chain bridging the electrodes; else 0;
* ``network``: 1 when a cluster winds along two independent lattice vectors (a network spanning the
  plane, paper Fig. 13(a)); else 0.

:func:`ersim.analysis.structure_averages` averages all of these over the frames of a results file after the
transient (so ``spanning`` and ``network`` become the fractions of the time with such a cluster).
"""

from __future__ import annotations

import math

import numpy as np

from ersim.geometry import PairList, pairs_within
from ersim.observables import FABRIC_NAMES

#: Default surface gap below which a pair counts as near contact [a].
CONTACT_GAP = 0.1


def check_contact_gap(contact_gap) -> None:
    """ValueError unless ``contact_gap`` [a] is a positive finite number."""
    if isinstance(contact_gap, bool) or not (isinstance(contact_gap, (int, float)) and 0.0 < contact_gap < math.inf):
        raise ValueError(f"contact_gap must be a positive finite number, got {contact_gap!r}")


def contact_fabric(positions: np.ndarray, lattice: np.ndarray | None, contact_gap: float = CONTACT_GAP) -> dict:
    """The fabric quantities of the module docstring for one frame (NaN but ``coordination`` = 0 with no pair)."""
    check_contact_gap(contact_gap)
    positions = np.asarray(positions, dtype=np.float64)
    return _fabric(pairs_within(positions, lattice, 2.0 + contact_gap), positions.shape[0])


def _fabric(pairs: PairList, n: int) -> dict:
    """:func:`contact_fabric` of the near-contact ``pairs`` among ``n`` spheres."""
    out = {"coordination": 2.0 * pairs.distance.size / n}
    if pairs.distance.size == 0:
        out.update(dict.fromkeys(FABRIC_NAMES[1:], math.nan))
        return out
    planar = pairs.r[:, :2] / np.linalg.norm(pairs.r[:, :2], axis=1)[:, None]
    nx, ny = planar[:, 0], planar[:, 1]
    out["fabric_xx"] = float(np.mean(nx * nx))
    out["fabric_yy"] = float(np.mean(ny * ny))
    out["fabric_xy"] = float(np.mean(nx * ny))
    out["compressional_fraction"] = float(np.mean(nx * ny < 0.0))
    out["log10_gap"] = float(np.mean(np.log10(np.maximum(pairs.distance - 2.0, 1e-300))))
    return out


def contact_clusters(positions: np.ndarray, lattice: np.ndarray | None, contact_gap: float = CONTACT_GAP) -> dict:
    """The cluster quantities of the module docstring for one frame.

    A walk over the near-contact bonds gives every sphere of a cluster an unwrapped position
    (its neighbour's plus the bond vector r); a bond that closes on an already placed sphere with a
    mismatch w = u_i + r - u_j != 0 is a winding of the cluster around the cell, w an integer combination of
    the lattice vectors. The rank of a cluster's windings is 0 (finite), 1 (a chain or band spanning the
    cell in one direction) or 2 (a network).
    """
    check_contact_gap(contact_gap)
    positions = np.asarray(positions, dtype=np.float64)
    return _clusters(pairs_within(positions, lattice, 2.0 + contact_gap), positions, lattice)


def _clusters(pairs: PairList, positions: np.ndarray, lattice: np.ndarray | None) -> dict:
    """:func:`contact_clusters` of the near-contact ``pairs`` of ``positions``."""
    n = positions.shape[0]
    neighbours: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(n)]
    for i, j, r in zip(pairs.i, pairs.j, pairs.r):
        neighbours[i].append((int(j), r))
        neighbours[j].append((int(i), -r))
    to_fractional = None if lattice is None else np.linalg.inv(lattice)
    unwrapped = np.full((n, 3), np.nan)
    components, spanning, network = [], False, False
    for root in range(n):
        if not np.isnan(unwrapped[root, 0]):
            continue
        unwrapped[root] = positions[root]
        queue, members, windings, bonded = [root], 1, [], bool(neighbours[root])
        while queue:
            i = queue.pop()
            for j, r in neighbours[i]:
                target = unwrapped[i] + r
                if np.isnan(unwrapped[j, 0]):
                    unwrapped[j] = target
                    members += 1
                    queue.append(j)
                elif to_fractional is not None:
                    winding = np.rint((target - unwrapped[j]) @ to_fractional)
                    if winding.any():
                        windings.append(winding)
        components.append((members, bonded))
        if windings:
            spanning |= any(w[1] != 0 for w in windings)
            network |= np.linalg.matrix_rank(np.array(windings)) >= 2
    return {
        "clusters": float(sum(bonded for _, bonded in components)),
        "largest_cluster": float(max(members for members, _ in components)),
        "spanning": float(spanning),
        "network": float(network),
    }


def frame_structure(positions: np.ndarray, lattice: np.ndarray | None, contact_gap: float = CONTACT_GAP) -> dict:
    """:func:`contact_fabric` and :func:`contact_clusters` of one frame from a single pair search."""
    check_contact_gap(contact_gap)
    positions = np.asarray(positions, dtype=np.float64)
    pairs = pairs_within(positions, lattice, 2.0 + contact_gap)
    return _fabric(pairs, positions.shape[0]) | _clusters(pairs, positions, lattice)
