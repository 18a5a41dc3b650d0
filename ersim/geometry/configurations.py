"""Initial particle configurations in the monolayer cell."""

from __future__ import annotations

import numpy as np

from .lattice import minimum_image, pairs_within


def random_monolayer(
    n_particles: int,
    lattice: np.ndarray,
    seed: int,
    min_gap: float = 0.05,
    max_attempts: int = 200_000,
) -> np.ndarray:
    """Seeded random non-overlapping sphere centres in the plane z = 0 of ``lattice``.

    Random sequential addition: each trial centre is uniform in the cell's first two
    lattice vectors and accepted if its gap to every sphere and image is >= ``min_gap`` [a].
    The same seed gives the same configuration. Returns (N, 3) positions [a].
    """
    rng = np.random.default_rng(seed)
    a1, a2 = lattice[0], lattice[1]
    placed = np.empty((0, 3))
    attempts = 0
    contact = 2.0 + min_gap
    while placed.shape[0] < n_particles:
        attempts += 1
        if attempts > max_attempts:
            raise ValueError(
                f"could not place {n_particles} non-overlapping spheres in the cell after {max_attempts} trials "
                f"(placed {placed.shape[0]}); lower the area fraction"
            )
        u, v = rng.random(2)
        trial = u * a1 + v * a2
        if placed.shape[0]:
            d = minimum_image(placed - trial, lattice)
            if np.min(np.linalg.norm(d, axis=1)) < contact:
                continue
        candidate = np.vstack([placed, trial])
        if pairs_within(candidate, lattice, contact).i.size:
            continue
        placed = candidate
    return placed
