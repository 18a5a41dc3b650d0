"""Lattices, pair search, validation and initial configurations (ersim.geometry)."""

import numpy as np
import pytest

from ersim import geometry as g


def test_monolayer_cell_area_fraction():
    lx, ly = g.monolayer_cell(25, 0.4, aspect=2.0)
    assert lx / ly == pytest.approx(2.0, rel=1e-14)
    assert 25 * np.pi / (lx * ly) == pytest.approx(0.4, rel=1e-14)


def test_sheared_lattice_integer_strain_same_lattice_points():
    base = g.sheared_lattice(10.0, 10.0, 16.0, 0.0)
    sheared = g.sheared_lattice(10.0, 10.0, 16.0, 1.0)
    # the sheared second vector is a1 + a2 of the base lattice: an integer combination
    coeff = sheared @ np.linalg.inv(base)
    assert np.allclose(coeff, np.round(coeff), atol=1e-12)
    assert abs(np.linalg.det(coeff)) == pytest.approx(1.0, abs=1e-12)


def test_reciprocal_lattice_duality():
    lat = g.sheared_lattice(7.0, 9.0, 16.0, 0.37)
    b = g.reciprocal_lattice(lat)
    assert np.allclose(lat @ b.T, 2 * np.pi * np.eye(3), atol=1e-12)
    # widths of the sheared cell: its y-width is still ly, x-width lx / sqrt(1 + strain^2) in the plane
    w = g.perpendicular_widths(lat)
    assert w[2] == pytest.approx(16.0, rel=1e-12)
    assert w[0] == pytest.approx(7.0 / np.sqrt(1 + 0.37**2), rel=1e-12)


@pytest.mark.parametrize(
    "lattice, message",
    [
        (np.zeros((3, 3)), "singular"),
        (np.diag([1.0, 1.0, -1.0]), "left-handed"),
        (np.eye(2), "shape"),
        (np.array([[1, 0, 0], [0, np.nan, 0], [0, 0, 1.0]]), "NaN"),
    ],
)
def test_bad_lattice(lattice, message):
    with pytest.raises(ValueError, match=message):
        g.validate_lattice(lattice)


def test_bad_positions():
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        g.validate_positions(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"particles \[1\]"):
        g.validate_positions([[0, 0, 0], [np.inf, 0, 0]])


def test_overlap_names_pair_and_amount():
    pos = np.array([[0.0, 0, 0], [1.5, 0, 0], [10, 0, 0]])
    with pytest.raises(ValueError, match=r"0 and 1 \(centre distance 1.5, overlap 0.5\)"):
        g.check_no_overlap(pos, None)


def test_overlap_across_periodic_boundary():
    lat = g.sheared_lattice(10.0, 10.0, 16.0, 0.0)
    pos = np.array([[0.5, 5.0, 0.0], [9.0, 5.0, 0.0]])  # 1.5 apart through the x boundary
    with pytest.raises(ValueError, match=r"overlap 0\.5"):
        g.check_no_overlap(pos, lat)


def test_pairs_within_matches_brute_force():
    rng = np.random.default_rng(3)
    lat = g.sheared_lattice(6.0, 5.0, 7.0, 0.43)
    pos = rng.random((6, 3)) @ lat
    cutoff = 4.5
    pl = g.pairs_within(pos, lat, cutoff)
    found = sorted((int(i), int(j), round(float(d), 9)) for i, j, d in zip(pl.i, pl.j, pl.distance))
    brute = []
    rng3 = range(-4, 5)
    for i in range(6):
        for j in range(i, 6):
            for n1 in rng3:
                for n2 in rng3:
                    for n3 in rng3:
                        n = np.array([n1, n2, n3])
                        if i == j and (not n.any() or n[np.flatnonzero(n)[0]] < 0):
                            continue
                        r = pos[j] + n @ lat - pos[i]
                        d = np.linalg.norm(r)
                        if d < cutoff:
                            brute.append((i, j, round(float(d), 9)))
    assert found == sorted(brute)
    # returned vectors are x_j + image - x_i
    for i, j, r in zip(pl.i, pl.j, pl.r):
        f = (r - (pos[j] - pos[i])) @ np.linalg.inv(lat)
        assert np.allclose(f, np.round(f), atol=1e-9)


def test_random_monolayer_seeded_and_non_overlapping():
    lat = g.monolayer_lattice(25, 0.4)
    a = g.random_monolayer(25, lat, seed=7)
    b = g.random_monolayer(25, lat, seed=7)
    c = g.random_monolayer(25, lat, seed=8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(a[:, 2] == 0.0)
    assert g.minimum_gap(a, lat) >= 0.05 - 1e-12
    g.check_no_overlap(a, lat)


def test_minimum_gap_pair_and_lone_sphere():
    assert g.minimum_gap(np.array([[0.0, 0, 0], [2.25, 0, 0]]), None) == pytest.approx(0.25)
    assert g.minimum_gap(np.zeros((1, 3)), None) == float("inf")
    lat = g.sheared_lattice(5.0, 6.0, 16.0)
    assert g.minimum_gap(np.zeros((1, 3)), lat) == pytest.approx(3.0)
