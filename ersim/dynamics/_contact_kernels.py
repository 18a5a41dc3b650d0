"""Numba kernel of the contact-floor projection (ersim.dynamics.integrator)."""

import numba
import numpy as np


@numba.njit(cache=True)
def project_pairs_gauss_seidel(
    positions, pair_i, pair_j, shifts, push_distance, accept_distance, target_distance, max_sweeps
):
    """Move pairs closer than ``push_distance`` apart to ``target_distance``, one pair at a time.

    Gauss-Seidel sweeps over the candidate pairs (i, j, image shift: r = x_j + shift - x_i), each pair pushed
    symmetrically along its line of centres using the positions as updated so far; repeats until a sweep
    finds no pair below ``accept_distance`` (< push_distance: a contact network that spans the periodic cell
    can keep a few pairs just below push_distance forever). ``positions`` is modified in place. Returns
    (pushes, settled); a pair closer than 1.5 (deep overlap) returns settled = False at once.
    """
    pushes = 0
    for _ in range(max_sweeps):
        violated = False
        for k in range(pair_i.size):
            i = pair_i[k]
            j = pair_j[k]
            rx = positions[j, 0] + shifts[k, 0] - positions[i, 0]
            ry = positions[j, 1] + shifts[k, 1] - positions[i, 1]
            rz = positions[j, 2] + shifts[k, 2] - positions[i, 2]
            d = np.sqrt(rx * rx + ry * ry + rz * rz)
            if d >= push_distance:
                continue
            if d < accept_distance:
                violated = True
            if d < 1.5:
                return pushes, False
            scale = 0.5 * (target_distance - d) / d
            positions[j, 0] += scale * rx
            positions[j, 1] += scale * ry
            positions[j, 2] += scale * rz
            positions[i, 0] -= scale * rx
            positions[i, 1] -= scale * ry
            positions[i, 2] -= scale * rz
            pushes += 1
        if not violated:
            return pushes, True
    return pushes, False
