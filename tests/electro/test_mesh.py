"""ersim.electro.mesh (particle-mesh Ewald operator, CG solve) and evaluate(method="fast") against the dense path.

Errors are norm-wise relative: |fast - dense| / |dense| over all particles (the energy and the virial as a
whole); the dense path is accurate to 1e-9, so it is the reference for both requested tolerances.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from ersim.electro import dipole_propagator, evaluate
from ersim.electro import mesh as mesh_module
from ersim.electro.ewald import beta_from_eps_ratio
from ersim.electro.mesh import (
    DipoleMeshOperator,
    far_field,
    mesh_parameters,
    spline_moduli,
)
from ersim.geometry import monolayer_lattice, pairs_within, random_monolayer, sheared_lattice

FIELD_Y = np.array([0.0, 1.0, 0.0])
FIELD_3D = np.array([0.3, 0.8, -0.52]) / np.linalg.norm([0.3, 0.8, -0.52])
CUBE = 11.0 * np.eye(3)


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(b))


@functools.cache
def _monolayer(n, strain, seed=5):
    lattice = monolayer_lattice(n, 0.4, strain=strain)
    return random_monolayer(n, lattice, seed=seed), lattice


@functools.cache
def _cube(n=50, seed=3, min_dist=2.1):
    """Random non-overlapping centres (images included) in CUBE (volume fraction 0.16 for n = 50)."""
    rng = np.random.default_rng(seed)
    points = []
    while len(points) < n:
        trial = rng.random(3) @ CUBE
        if points:
            d = np.asarray(points) - trial
            d -= np.round(d / 11.0) * 11.0
            if np.linalg.norm(d, axis=1).min() < min_dist:
                continue
        points.append(trial)
    return np.array(points), CUBE


CASES = [(n, strain) for n in (25, 100, 400) for strain in (0.0, 0.3, 0.7)]


def test_bspline_partition_of_unity_and_moduli():
    """sum_j M_P(w + j) = 1, sum_j M_P'(w + j) = 0 (B-spline facts); M_4 at integers 1/6, 2/3, 1/6; and
    |b(m)|^2 = 1 at m = 0 (Essmann Eq. 4.4)."""
    from ersim.electro._mesh_kernels import bspline_values

    for order in (4, 6, 8):
        for w in (0.0, 0.137, 0.5, 0.999):
            vals, dvals = bspline_values(w, order)
            assert vals.sum() == pytest.approx(1.0, abs=1e-14)
            assert dvals.sum() == pytest.approx(0.0, abs=1e-13)
            assert (vals >= 0.0).all()
        assert spline_moduli(16, order)[0] == pytest.approx(1.0, rel=1e-14)
    vals, _ = bspline_values(0.0, 4)
    np.testing.assert_allclose(vals, [0.0, 1 / 6, 2 / 3, 1 / 6], atol=1e-15)


@pytest.mark.parametrize(("n", "strain"), CASES)
def test_operator_matches_dense_propagator(n, strain):
    """T p of the mesh operator against the dense Ewald T @ p for random p, at the default tolerance 1e-4
    (and 1e-7 for N <= 100)."""
    positions, lattice = _monolayer(n, strain)
    dense = dipole_propagator(positions, lattice)
    p = np.random.default_rng(n).normal(size=(n, 3))
    reference = (dense @ p.ravel()).reshape(n, 3)
    for tolerance in (1e-4, 1e-7) if n <= 100 else (1e-4,):
        operator = DipoleMeshOperator(positions, lattice, mesh_parameters(positions, lattice, tolerance))
        assert _rel(operator.apply(p), reference) < tolerance


def test_operator_matches_dense_propagator_cubic_cell():
    positions, lattice = _cube()
    dense = dipole_propagator(positions, lattice)
    p = np.random.default_rng(0).normal(size=positions.shape)
    reference = (dense @ p.ravel()).reshape(-1, 3)
    for tolerance in (1e-4, 1e-7):
        params = mesh_parameters(positions, lattice, tolerance)
        assert _rel(DipoleMeshOperator(positions, lattice, params).apply(p), reference) < tolerance
        assert params.order in (4, 6, 8)


def _compare(fast, dense, tolerance):
    assert fast.method == "fast" and dense.method == "dense"
    assert _rel(fast.dipoles, dense.dipoles) < tolerance
    assert abs(fast.energy - dense.energy) < tolerance * abs(dense.energy)
    assert _rel(fast.forces, dense.forces) < tolerance
    assert _rel(fast.virial, dense.virial) < tolerance
    assert fast.n_near_pairs == dense.n_near_pairs
    assert fast.pair_forces is None
    assert 0 < fast.iterations < 50 and fast.residual < 0.1 * tolerance


@pytest.mark.parametrize(("n", "strain"), CASES)
def test_fast_evaluate_matches_dense(n, strain):
    """Dipoles, energy, forces and virial of method="fast" against "dense", near field on (eps_p/eps = 10)."""
    positions, lattice = _monolayer(n, strain)
    dense = evaluate(positions, lattice, 10.0, method="dense")
    for tolerance in (1e-4, 1e-7) if n <= 100 else (1e-4,):
        _compare(evaluate(positions, lattice, 10.0, method="fast", tolerance=tolerance), dense, tolerance)


@pytest.mark.parametrize("eps_ratio", [0.25, 40.0])
def test_fast_evaluate_matches_dense_cubic_cell(eps_ratio):
    """A 3-D cell with an oblique field, beta < 0 and beta near 1, near field on and off."""
    positions, lattice = _cube()
    for near_field in (True, False):
        dense = evaluate(positions, lattice, eps_ratio, FIELD_3D, near_field, method="dense")
        for tolerance in (1e-4, 1e-7):
            fast = evaluate(positions, lattice, eps_ratio, FIELD_3D, near_field, method="fast", tolerance=tolerance)
            _compare(fast, dense, tolerance)


def test_independent_of_alpha_and_grid():
    """Results change by less than the tolerance between splitting parameters and between a grid and one
    twice as fine (and the dense reference agrees with each)."""
    positions, lattice = _monolayer(100, 0.3)
    beta = beta_from_eps_ratio(10.0)
    tolerance = 1e-5
    runs = []
    for alpha in (0.15, 0.3, 0.5):
        params = mesh_parameters(positions, lattice, tolerance, alpha=alpha)
        assert params.alpha == alpha
        runs.append(far_field(positions, lattice, beta, FIELD_Y, params=params))
        finer = mesh_module.MeshParameters(alpha, params.r_cut, tuple(2 * k for k in params.grid), 8, tolerance)
        runs.append(far_field(positions, lattice, beta, FIELD_Y, params=finer))
    assert len({run.params.grid for run in runs}) == 6
    for run in runs[1:]:
        assert _rel(run.dipoles, runs[0].dipoles) < tolerance
        assert _rel(run.forces, runs[0].forces) < tolerance
        assert _rel(run.virial, runs[0].virial) < tolerance


def test_translation_and_relabelling_invariance():
    """Moving particles by lattice vectors changes nothing (to round-off); relabelling permutes the answers;
    a rigid translation of all particles (which moves them relative to the mesh) changes them by less than
    the tolerance."""
    positions, lattice = _monolayer(100, 0.3)
    base = evaluate(positions, lattice, 10.0, method="fast")
    rng = np.random.default_rng(1)
    moved = positions + rng.integers(-2, 3, size=(100, 3)) @ lattice
    again = evaluate(moved, lattice, 10.0, method="fast")
    np.testing.assert_allclose(again.dipoles, base.dipoles, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.forces, base.forces, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.virial, base.virial, rtol=0, atol=1e-10)
    order = rng.permutation(100)
    relabelled = evaluate(positions[order], lattice, 10.0, method="fast")
    np.testing.assert_allclose(relabelled.dipoles, base.dipoles[order], rtol=0, atol=1e-10)
    np.testing.assert_allclose(relabelled.forces, base.forces[order], rtol=0, atol=1e-10)
    translated = evaluate(positions + np.array([0.37, -1.91, 0.0]), lattice, 10.0, method="fast")
    assert _rel(translated.dipoles, base.dipoles) < 1e-4
    assert _rel(translated.forces, base.forces) < 1e-4
    assert _rel(translated.virial, base.virial) < 1e-4
    assert _rel(translated.dipoles, base.dipoles) > 0.0  # the mesh does move relative to the particles


def test_cell_replicated_in_plane():
    """The cell replicated 2 x 2 in the plane (sheared, strain 0.3) gives the same per-particle dipoles and
    forces and the same energy and virial per particle as the original cell."""
    positions, lattice = _monolayer(100, 0.3)
    base = evaluate(positions, lattice, 10.0, method="fast")
    big = sheared_lattice(2 * lattice[0, 0], 2 * lattice[1, 1], lattice[2, 2], strain=0.3)
    copies = [positions + i * lattice[0] + j * lattice[1] for i in (0, 1) for j in (0, 1)]
    replicated = evaluate(np.vstack(copies), big, 10.0, method="fast")
    tiled = np.vstack([base.dipoles] * 4)
    assert _rel(replicated.dipoles, tiled) < 1e-4
    assert _rel(replicated.forces, np.vstack([base.forces] * 4)) < 1e-4
    assert replicated.energy / 400 == pytest.approx(base.energy / 100, rel=1e-4)
    assert _rel(replicated.virial / 4, base.virial) < 1e-4


def _near_contact_chains(seed=4):
    """162 spheres in chains of 2 to 8 along the field (y) at gaps 1e-6 a (131 such pairs), ten columns 4.5 a
    apart with random offsets, chains 0.3 to 1.5 a apart; sheared cell at strain 0.3."""
    rng = np.random.default_rng(seed)
    lattice = sheared_lattice(45.0, 44.0, 16.0, strain=0.3)
    step = 2.0 * (1.0 + 5e-7)
    positions = []
    for column in range(10):
        x, y = 4.5 * column + rng.uniform(0.0, 0.4), rng.uniform(0.0, 3.0)
        while True:
            length = int(rng.integers(2, 9))
            if y + step * length > 41.5:
                break
            positions += [[x, y + step * k, 0.0] for k in range(length)]
            y += step * length + rng.uniform(0.3, 1.5)
    return np.array(positions), lattice


def test_iterations_bounded_for_near_contact_chains():
    """Chains along the field with gaps 1e-6 a (the contact floor), eps_p/eps = 40 (beta = 0.93) and 0.25:
    conjugate gradients converge in a bounded number of iterations (measured 9 and 14 at 1e-4 and 1e-7 for
    eps_p/eps = 40), and the answers match the dense path."""
    positions, lattice = _near_contact_chains()
    assert positions.shape == (162, 3)
    assert np.count_nonzero(pairs_within(positions, lattice, 2.0 + 1.1e-6).distance > 2.0) == 131
    for eps_ratio in (40.0, 0.25):
        dense = evaluate(positions, lattice, eps_ratio, method="dense")
        for tolerance in (1e-4, 1e-7):
            fast = evaluate(positions, lattice, eps_ratio, method="fast", tolerance=tolerance)
            _compare(fast, dense, tolerance)
            assert fast.iterations <= 20


def test_auto_switches_at_the_crossover(monkeypatch):
    """auto: dense below FAST_FROM_N or without a lattice (pair forces present), fast from it on; the default
    method is dense whatever N (existing runs keep their numbers)."""
    evaluate_module = __import__("ersim.electro.evaluate", fromlist=["FAST_FROM_N"])
    positions, lattice = _monolayer(25, 0.3)
    assert evaluate_module.FAST_FROM_N > 25
    small = evaluate(positions, lattice, 4.0, method="auto")
    assert small.method == "dense" and small.pair_forces.shape == (25, 25, 3) and small.mesh_params is None
    assert evaluate(positions, None, 4.0, method="auto").method == "dense"
    monkeypatch.setattr(evaluate_module, "FAST_FROM_N", 25)
    large = evaluate(positions, lattice, 4.0, method="auto")
    assert evaluate(positions, lattice, 4.0).method == "dense"
    assert large.method == "fast" and large.pair_forces is None and large.mesh_params.tolerance == 1e-4
    assert _rel(large.forces, small.forces) < 1e-4


def test_bad_input(monkeypatch):
    positions, lattice = _monolayer(25, 0.3)
    for tolerance in (0.0, 1e-12, 1e-2, 0.5, -1e-5, float("nan"), "x"):
        with pytest.raises(ValueError, match="tolerance"):
            evaluate(positions, lattice, 4.0, method="fast", tolerance=tolerance)
    with pytest.raises(ValueError, match="method"):
        evaluate(positions, lattice, 4.0, method="pme")
    with pytest.raises(ValueError, match="periodic lattice"):
        evaluate(positions, None, 4.0, method="fast")
    overlapping = positions.copy()
    overlapping[1] = overlapping[0] + np.array([1.9, 0.0, 0.0])
    with pytest.raises(ValueError, match="overlap"):
        evaluate(overlapping, lattice, 4.0, method="fast")
    monkeypatch.setattr(mesh_module, "MAX_ITERATIONS", 2)
    with pytest.raises(ValueError, match=r"did not converge in 2 iterations \(relative residual [0-9.e-]+"):
        evaluate(positions, lattice, 40.0, method="fast", tolerance=1e-10)
