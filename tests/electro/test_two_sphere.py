"""Tests of the exact two-dielectric-sphere dipole response and the paper Eq. 34 force functions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ersim.electro import _two_sphere_series as series
from ersim.electro import two_sphere as ts
from ersim.electro.dielectric import beta_from_eps_ratio
from ersim.runtime import single_threaded_blas


@pytest.fixture(autouse=True)
def _single_thread_blas():
    """Dense solves of a few hundred unknowns: BLAS threads only add contention on a shared machine."""
    with single_threaded_blas():
        yield


def point_dipole_pair(s: float, eps_ratio: float, field: np.ndarray) -> np.ndarray:
    """Dipoles (units 4 pi eps a^3 beta E) of two point dipoles with mutual induction, by a direct 6x6 solve.

    p_i = e + beta s^-3 (3 d d - I) p_j with d = e_z: the field of a point dipole, no closed form used.
    """
    beta = beta_from_eps_ratio(eps_ratio)
    d = np.array([0.0, 0.0, 1.0])
    propagator = beta * (3.0 * np.outer(d, d) - np.eye(3)) / s**3
    system = np.block([[np.eye(3), -propagator], [-propagator, np.eye(3)]])
    return np.linalg.solve(system, np.concatenate([field, field])).reshape(2, 3)


@pytest.mark.parametrize("eps_ratio", [0.1, 2.0, 4.0, 40.0])
@pytest.mark.parametrize("s", [2.0, 2.3, 3.7])
def test_far_field_is_point_dipoles_with_mutual_induction(eps_ratio, s):
    p_par, p_perp, dp_par, dp_perp = ts.pair_dipole_response_far_field(s, eps_ratio)
    dipoles_par = point_dipole_pair(s, eps_ratio, np.array([0.0, 0.0, 1.0]))
    dipoles_perp = point_dipole_pair(s, eps_ratio, np.array([1.0, 0.0, 0.0]))
    assert np.allclose(dipoles_par[:, 2], p_par, rtol=1e-14)
    assert np.allclose(dipoles_perp[:, 0], p_perp, rtol=1e-14)
    h = 1e-5
    fd_par = (
        point_dipole_pair(s + h, eps_ratio, np.array([0, 0, 1.0]))[0, 2]
        - point_dipole_pair(s - h, eps_ratio, np.array([0, 0, 1.0]))[0, 2]
    ) / (2 * h)
    fd_perp = (
        point_dipole_pair(s + h, eps_ratio, np.array([1.0, 0, 0]))[0, 0]
        - point_dipole_pair(s - h, eps_ratio, np.array([1.0, 0, 0]))[0, 0]
    ) / (2 * h)
    assert dp_par == pytest.approx(fd_par, rel=1e-8)
    assert dp_perp == pytest.approx(fd_perp, rel=1e-8)


@pytest.mark.parametrize("eps_ratio", [0.2, 4.0, 10.0])
def test_one_multipole_series_reduces_to_far_field(eps_ratio):
    """With only n = 1 retained the twin-multipole system is the point-dipole system."""
    for s in (2.0, 2.5, 6.0):
        far = ts.pair_dipole_response_far_field(s, eps_ratio)
        for m in (0, 1):
            p, dp = series.dipole_series(s, eps_ratio, m, 1)
            assert p == pytest.approx(far[m], rel=1e-14)
            assert dp == pytest.approx(far[2 + m], rel=1e-13)


def test_touching_conducting_spheres_transverse_dipole():
    """eps_ratio -> infinity (alpha_k -> k/(k+1)) at contact, field across the line of centres: each sphere's
    dipole is (3/4) zeta(3) of the isolated one, i.e. a transverse pair polarizability (3/2) zeta(3) 4 pi eps a^3
    (touching conducting spheres by images: Sten & Nikoskinen 1995, J. Electrostatics, pp. 267-277; close-approach
    forms: Lekner 2010, J. Electrostatics)."""
    from scipy.special import zeta

    p_perp, _ = series.dipole_series(2.0, 1e12, 1, 200)
    assert p_perp == pytest.approx(0.75 * zeta(3.0), abs=1e-11)
    # and the dielectric values approach it monotonically from above
    values = [series.converged_dipole(2.0, eps, 1)[0] for eps in (10.0, 40.0, 100.0)]
    assert values[0] > values[1] > values[2] > 0.75 * zeta(3.0)


@pytest.mark.parametrize("eps_ratio", [0.25, 2.0, 10.0])
def test_table_matches_direct_series(eps_ratio):
    """Cubic-Hermite table against the converged series at random separations, contact included."""
    rng = np.random.default_rng(7)
    s = np.concatenate([[2.0], 2.0 + np.exp(rng.uniform(np.log(1e-6), np.log(70.0), 25))])
    table = np.array(ts.pair_dipole_response(s, eps_ratio)).T
    direct = np.array([ts.pair_dipole_response_series(x, eps_ratio)[:4] for x in s])
    assert np.abs(table[:, :2] - direct[:, :2]).max() < 1e-9
    slope_error = np.abs(table[:, 2:] - direct[:, 2:]) / np.maximum(1.0, np.abs(direct[:, 2:]))
    assert slope_error.max() < 5e-7


@pytest.mark.parametrize("eps_ratio", [0.25, 4.0, 10.0])
def test_series_derivative_matches_finite_difference(eps_ratio):
    for s in (2.0005, 2.05, 3.0):
        h = 1e-5
        plus = ts.pair_dipole_response_series(s + h, eps_ratio)
        minus = ts.pair_dipole_response_series(s - h, eps_ratio)
        exact = ts.pair_dipole_response_series(s, eps_ratio)
        for c in (0, 1):
            fd = (plus[c] - minus[c]) / (2 * h)
            assert exact[2 + c] == pytest.approx(fd, rel=1e-6, abs=1e-9)


def test_table_derivative_is_derivative_of_table():
    """The returned dp/ds is the derivative of the returned p (needed for energy-consistent forces), also
    across the node where the interpolation variable changes from s to u."""
    switch = ts._table(4.0).s_nodes[ts._table(4.0).n_linear]
    s = np.array([2.0 + 1e-4, 2.0007, 2.03, 2.4, 3.3, 7.0, 20.0, switch])
    h = 1e-7
    plus = ts.pair_dipole_response(s + h, 4.0)
    minus = ts.pair_dipole_response(s - h, 4.0)
    value = ts.pair_dipole_response(s, 4.0)
    for c in (0, 1):
        fd = (plus[c] - minus[c]) / (2 * h)
        assert np.allclose(value[2 + c], fd, rtol=1e-6, atol=1e-9)


def test_preconditioned_sweep_equals_direct_solves():
    s = 2.0 + np.array([0.0, 1e-5, 3e-5, 2e-4, 1e-3, 4e-3])
    p, dp = series.dipole_series_sweep(s, 10.0, 0, 200)
    direct = np.array([series.dipole_series(x, 10.0, 0, 200) for x in s])
    assert np.allclose(p, direct[:, 0], rtol=1e-13, atol=0)
    assert np.allclose(dp, direct[:, 1], rtol=1e-11, atol=0)


def test_response_goes_to_far_field_at_large_separation():
    """Beyond the table the far field is returned; the excess decays as s^-8 with the quadrupole-coupling
    coefficients 9 beta alpha_2 (parallel) and 3 beta alpha_2 (perpendicular), alpha_2 = 2(eps-1)/(2 eps+3)."""
    eps_ratio = 4.0
    beta = beta_from_eps_ratio(eps_ratio)
    alpha_2 = 2.0 * (eps_ratio - 1.0) / (2.0 * eps_ratio + 3.0)
    s = np.array([30.0, 40.0, 55.0])
    exact = np.array(ts.pair_dipole_response(s, eps_ratio))
    far = np.array(ts.pair_dipole_response_far_field(s, eps_ratio))
    assert np.allclose((exact[0] - far[0]) * s**8, 9 * beta * alpha_2, rtol=2e-2)
    assert np.allclose((exact[1] - far[1]) * s**8, 3 * beta * alpha_2, rtol=2e-2)
    beyond = ts._table(eps_ratio).s_end + np.array([1e-9, 1.0, 1e3])
    assert np.allclose(
        np.array(ts.pair_dipole_response(beyond, eps_ratio)),
        np.array(ts.pair_dipole_response_far_field(beyond, eps_ratio)),
        rtol=1e-13,
        atol=0,
    )


def test_shapes_and_scalars():
    s = np.full((2, 3), 2.5)
    out = ts.pair_dipole_response(s, 4.0)
    assert all(a.shape == (2, 3) for a in out)
    assert ts.pair_dipole_response(2.5, 4.0)[0].shape == ()
    assert all(a.shape == (2, 3) for a in ts.two_sphere_force_functions(s, 4.0))


@pytest.mark.parametrize("bad", [1.0, 0.0, -2.0, float("nan"), float("inf"), "x"])
def test_bad_eps_ratio(bad):
    with pytest.raises(ValueError):
        ts.pair_dipole_response(2.5, bad)
    with pytest.raises(ValueError):
        ts.two_sphere_force_functions(2.5, bad, near_field=False)


def test_unit_eps_ratio_message_and_bad_separation():
    with pytest.raises(ValueError, match="not polarised"):
        ts.pair_dipole_response(2.5, 1.0)
    with pytest.raises(ValueError, match="overlap"):
        ts.pair_dipole_response(np.array([2.5, 1.9]), 4.0)
    with pytest.raises(ValueError, match="finite"):
        ts.pair_dipole_response(np.nan, 4.0)
    for out_of_range in (41.0, 0.02, 1e3):
        with pytest.raises(ValueError, match="exact two-sphere near field"):
            ts.pair_dipole_response(2.5, out_of_range)
    assert np.isfinite(ts.two_sphere_force_functions(2.5, 1e3, near_field=False)).all()
    assert ts.pair_dipole_response(2.0 - 1e-12, 4.0)[0] == ts.pair_dipole_response(2.0, 4.0)[0]


# --- independent check: the fields of the multipole solution, evaluated directly (no addition theorem) ----


def legendre_with_derivative(n_max: int, x: np.ndarray):
    """P_n(x) and P_n'(x), n = 0 ... n_max, by the three-term recurrences (shape (n_max+1,) + x.shape)."""
    p = np.zeros((n_max + 2,) + x.shape)
    dp = np.zeros_like(p)
    p[0] = 1.0
    p[1] = x
    dp[1] = 1.0
    for n in range(1, n_max + 1):
        p[n + 1] = ((2 * n + 1) * x * p[n] - n * p[n - 1]) / (n + 1)
        dp[n + 1] = dp[n - 1] + (2 * n + 1) * p[n]
    return p[: n_max + 1], dp[: n_max + 1]


def multipole_field(points: np.ndarray, centre: np.ndarray, coeffs: np.ndarray, m: int, regular: bool):
    """Potential and field -grad(phi) of sum_n c_n R_n(r) Y_n^m(th) cos(m ph) about `centre` (axes e_x, e_z).

    Y_n^0 = P_n(cos th), Y_n^1 = sin th P_n'(cos th); R_n = r^n (regular) or r^-(n+1) (irregular).
    """
    rel = points - centre
    r = np.linalg.norm(rel, axis=1)
    rho = np.hypot(rel[:, 0], rel[:, 1])
    x, sin_th = rel[:, 2] / r, rho / r
    cos_ph = np.where(rho > 0, rel[:, 0] / np.where(rho > 0, rho, 1.0), 1.0)
    sin_ph = np.where(rho > 0, rel[:, 1] / np.where(rho > 0, rho, 1.0), 0.0)
    n_max = coeffs.size
    p, dp = legendre_with_derivative(n_max, x)
    n = np.arange(1, n_max + 1)[:, None]
    if m == 0:
        y, y_th, y_over_sin = p[1:], -sin_th * dp[1:], np.zeros_like(p[1:])
    else:
        y, y_th, y_over_sin = sin_th * dp[1:], n * (n + 1) * p[1:] - x * dp[1:], dp[1:]
    if regular:
        radial, radial_dr = r**n, n * r ** (n - 1)
    else:
        radial, radial_dr = r ** -(n + 1.0), -(n + 1) * r ** -(n + 2.0)
    c = coeffs[:, None]
    cos_m, sin_m = (1.0, 0.0) if m == 0 else (cos_ph, sin_ph)
    phi = np.sum(c * radial * y, axis=0) * cos_m
    g_r = np.sum(c * radial_dr * y, axis=0) * cos_m
    g_th = np.sum(c * radial / r * y_th, axis=0) * cos_m
    g_ph = -m * np.sum(c * radial / r * y_over_sin, axis=0) * sin_m
    e_r = rel / r[:, None]
    e_th = np.stack([x * cos_ph, x * sin_ph, -sin_th], axis=1)
    e_ph = np.stack([-sin_ph, cos_ph, np.zeros_like(x)], axis=1)
    grad = g_r[:, None] * e_r + g_th[:, None] * e_th + g_ph[:, None] * e_ph
    return phi, -grad


def exterior_field(points, s, eps_ratio, tilt, n_terms):
    """Exterior potential and field for a unit field e = (sin tilt, 0, cos tilt), spheres at 0 and s e_z."""
    phi = -(points @ np.array([np.sin(tilt), 0.0, np.cos(tilt)]))
    field = np.tile([np.sin(tilt), 0.0, np.cos(tilt)], (points.shape[0], 1))
    for m, weight in ((0, np.cos(tilt)), (1, np.sin(tilt))):
        a, _ = series.multipole_coefficients(s, eps_ratio, m, n_terms)
        b = (-1.0) ** (np.arange(1, n_terms + 1) + 1) * a
        for centre, coeffs in ((np.zeros(3), a), (np.array([0.0, 0.0, s]), b)):
            dphi, dfield = multipole_field(points, centre, weight * coeffs, m, regular=False)
            phi, field = phi + dphi, field + dfield
    return phi, field


@pytest.mark.parametrize("eps_ratio, s", [(10.0, 2.3), (0.2, 2.5), (40.0, 3.0)])
def test_boundary_conditions_on_sphere_surface(eps_ratio, s):
    """Potential and normal displacement are continuous on sphere 1; interior C_n = A_n (1 - 1/alpha_n)."""
    n_terms = 120
    tilt = 0.6
    th, ph = np.meshgrid(np.linspace(0.01, np.pi - 0.01, 25), np.linspace(0.0, 2 * np.pi, 8, endpoint=False))
    normal = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    phi_out, field_out = exterior_field(normal * (1.0 + 1e-13), s, eps_ratio, tilt, n_terms)
    phi_in = np.zeros(normal.shape[0])
    field_in = np.zeros_like(normal)
    alpha = series.alpha_coefficients(eps_ratio, n_terms)
    for m, weight in ((0, np.cos(tilt)), (1, np.sin(tilt))):
        a, _ = series.multipole_coefficients(s, eps_ratio, m, n_terms)
        dphi, dfield = multipole_field(normal, np.zeros(3), weight * a * (1.0 - 1.0 / alpha), m, regular=True)
        phi_in, field_in = phi_in + dphi, field_in + dfield
    # the interior also holds the constant k = 0 term of sphere 2's re-expansion (m = 0), left out above
    jump = phi_out - phi_in
    assert np.abs(jump - jump.mean()).max() < 1e-10 * np.abs(phi_out).max()
    d_out = np.sum(field_out * normal, axis=1)
    d_in = eps_ratio * np.sum(field_in * normal, axis=1)
    assert np.abs(d_out - d_in).max() < 1e-9 * np.abs(d_out).max()


@pytest.mark.parametrize("eps_ratio, s", [(10.0, 2.01), (40.0, 2.05), (4.0, 2.5), (0.2, 2.2), (2.0, 3.0)])
def test_maxwell_stress_force_equals_energy_derivative(eps_ratio, s):
    """Force on sphere 1 from the Maxwell stress eps (E E - E^2 I / 2) integrated over the sphere |x| = s/2
    equals paper Eq. 34 with the force functions from -dW/dx (units eps = a = |E| = 1). Near contact this is
    the independent check of the large f_par (eps_ratio 10: f_par(2.01) = 5.73, above the printed contact 5.20).
    """
    tilt = 0.7
    n_terms = 200
    # Gauss-Legendre in v, cos(th) = 1 - 2 v^2: nodes clustered at th = 0, the point closest to sphere 2
    v, w = np.polynomial.legendre.leggauss(200)
    v, w = (v + 1.0) / 2.0, w / 2.0
    cos_th, weights = 1.0 - 2.0 * v**2, 4.0 * v * w
    n_phi = 8
    ph = 2 * np.pi * np.arange(n_phi) / n_phi
    ct, cp = np.meshgrid(cos_th, ph, indexing="ij")
    st = np.sqrt(1.0 - ct**2)
    normal = np.stack([st * np.cos(cp), st * np.sin(cp), ct], axis=-1).reshape(-1, 3)
    area = (np.repeat(weights, n_phi) * (2 * np.pi / n_phi)) * (s / 2) ** 2
    _, field = exterior_field(normal * (s / 2), s, eps_ratio, tilt, n_terms)
    e_n = np.sum(field * normal, axis=1)
    traction = field * e_n[:, None] - 0.5 * np.sum(field**2, axis=1)[:, None] * normal
    force_stress = np.sum(traction * area[:, None], axis=0)

    beta = beta_from_eps_ratio(eps_ratio)
    p_par, p_perp, dp_par, dp_perp = ts.pair_dipole_response_series(s, eps_ratio)[:4]
    f_par, f_perp, f_r = ts.force_functions_from_response(s, eps_ratio, p_par, p_perp, dp_par, dp_perp)
    unit = 12 * np.pi * beta**2 / s**4
    # line of centres e_r = +e_z; th = tilt; e_th = -e_x (direction of increasing angle from the field)
    expected = unit * np.array(
        [-f_r * np.sin(2 * tilt), 0.0, 2 * f_par * np.cos(tilt) ** 2 - f_perp * np.sin(tilt) ** 2]
    )
    assert np.allclose(force_stress, expected, rtol=0, atol=1e-10 * np.abs(expected).max())


# --- paper Table I ------------------------------------------------------------------------------------

TABLE_I = str(Path(__file__).resolve().parents[2] / "ersim" / "data" / "table1_two_sphere_forces.csv")

#: Entries of Table I that differ from the converged solution by more than 0.01:
#: (eps_ratio, r/a, function, column) -> (converged value, printed value). The near-field values are
#: converged to < 1e-8 in the truncation study (benchmarks/two_sphere_convergence.py) and checked against the
#: Maxwell-stress force above; the FF values are the closed form of two point dipoles with mutual induction,
#: checked against a direct solve above. The printed eps_ratio = 10 contact row (f_par 5.20 / 5.17) matches the
#: converged f_par only at a gap of 0.016 a (f_par(2.01) = 5.73): an under-resolved series at contact.
#: The printed eps_ratio = 2 f_par at r/a = 3, 2.5, 2.2 (1.09, 1.11, 1.27) does not follow the smooth converged
#: curve (1.058, 1.129, 1.256). The printed FF column is off by up to 0.027 from the closed form.
TABLE_I_DEVIATIONS = {
    (2, 3, "f_par", "K"): (1.05814, 1.09),
    (2, 3, "f_par", "NF"): (1.05814, 1.09),
    (2, 3, "f_par", "FF"): (1.03809, 1.06),
    (2, 3, "f_perp", "FF"): (0.98174, 0.97),
    (2, 2.5, "f_par", "K"): (1.12917, 1.11),
    (2, 2.5, "f_par", "NF"): (1.12917, 1.11),
    (2, 2.5, "f_par", "FF"): (1.06721, 1.08),
    (2, 2.5, "f_perp", "NF"): (0.93397, 0.96),
    (2, 2.2, "f_par", "K"): (1.25559, 1.27),
    (2, 2.2, "f_par", "NF"): (1.25559, 1.27),
    (2, 2, "f_par", "K"): (1.51071, 1.50),
    (2, 2, "f_par", "NF"): (1.51071, 1.50),
    (2, 2, "f_perp", "FF"): (0.94031, 0.93),
    (10, 3, "f_par", "FF"): (1.12111, 1.14),
    (10, 3, "f_perp", "FF"): (0.94668, 0.92),
    (10, 2.5, "f_perp", "FF"): (0.91049, 0.90),
    (10, 2.2, "f_r", "FF"): (1.08738, 1.10),
    (10, 2, "f_par", "K"): (7.28701, 5.20),
    (10, 2, "f_par", "NF"): (7.28701, 5.17),
    (10, 2, "f_perp", "NF"): (0.61922, 0.63),
    (10, 2, "f_r", "K"): (1.50349, 1.46),
    (10, 2, "f_r", "NF"): (1.50349, 1.44),
    (10, 2, "f_r", "FF"): (1.12527, 1.15),
}


def table_i_rows():
    import csv

    with open(TABLE_I) as handle:
        return list(csv.DictReader(line for line in handle if not line.startswith("#")))


def test_table_i():
    """Exact (NF) functions against the K and NF columns, point-dipole (FF) functions against FF: within 0.01
    of the printed two-decimal values, except the listed deviations, where the converged values are asserted."""
    checked = set()
    for row in table_i_rows():
        eps_ratio, s = float(row["eps_ratio"]), float(row["r_over_a"])
        exact = ts.two_sphere_force_functions(s, eps_ratio)
        far = ts.two_sphere_force_functions(s, eps_ratio, near_field=False)
        for i, name in enumerate(("f_par", "f_perp", "f_r")):
            for column, value in (("K", exact[i]), ("NF", exact[i]), ("FF", far[i])):
                printed = float(row[f"{name}_{column}"])
                key = (eps_ratio, s, name, column)
                if key in TABLE_I_DEVIATIONS:
                    converged, listed = TABLE_I_DEVIATIONS[key]
                    assert listed == printed
                    assert value == pytest.approx(converged, abs=2e-5)
                    assert abs(value - printed) > 0.01
                    checked.add(key)
                else:
                    assert value == pytest.approx(printed, abs=0.01), key
    assert checked == set(TABLE_I_DEVIATIONS)


def test_far_field_force_functions_closed_form():
    eps_ratio, s = 10.0, np.array([2.0, 2.7, 5.0])
    b = beta_from_eps_ratio(eps_ratio) / s**3
    f_par, f_perp, f_r = ts.two_sphere_force_functions(s, eps_ratio, near_field=False)
    assert np.allclose(f_par, 1 / (1 - 2 * b) ** 2, rtol=1e-14)
    assert np.allclose(f_perp, 1 / (1 + b) ** 2, rtol=1e-14)
    assert np.allclose(f_r, 1 / ((1 - 2 * b) * (1 + b)), rtol=1e-14)
    assert f_r[0] == pytest.approx(1.0 / 0.888671875, rel=1e-14)  # = 1.12527; printed FF column: 1.15


def test_table_cache_roundtrip(tmp_path, monkeypatch):
    """The table is written under cache_dir(), reloaded identically, and rebuilt if the file is unusable."""
    monkeypatch.setenv("ERSIM_CACHE_DIR", str(tmp_path))
    eps_ratio = 3.0
    monkeypatch.delitem(ts._TABLES, eps_ratio, raising=False)
    built = ts._table(eps_ratio)
    path = ts._DipoleTable.path(eps_ratio)
    assert path.parent == tmp_path and path.exists()
    loaded = ts._DipoleTable.load(eps_ratio)
    assert loaded is not None and np.array_equal(loaded.nodes, built.nodes)
    path.write_bytes(b"not an npz file")
    assert ts._DipoleTable.load(eps_ratio) is None
    monkeypatch.delitem(ts._TABLES, eps_ratio)
    rebuilt = ts._table(eps_ratio)
    assert np.array_equal(rebuilt.nodes, built.nodes)
    assert ts._DipoleTable.load(eps_ratio) is not None


def test_unwritable_cache_still_gives_the_table(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(ts._DipoleTable, "path", staticmethod(lambda eps: blocker / "sub" / "table.npz"))
    monkeypatch.delitem(ts._TABLES, 5.0, raising=False)
    with pytest.warns(RuntimeWarning, match="not cached"):
        p_par = ts.pair_dipole_response(2.3, 5.0)[0]
    assert p_par == pytest.approx(ts.pair_dipole_response_series(2.3, 5.0)[0], abs=2e-9)
    monkeypatch.delitem(ts._TABLES, 5.0)


@pytest.mark.parametrize("eps_ratio, m", [(4.0, 0), (0.25, 1)])
def test_truncation_rule_error_at_contact(eps_ratio, m):
    """The rule's result at contact agrees with a solve using twice as many multipoles."""
    p, dp, n_terms = series.converged_dipole(2.0, eps_ratio, m)
    p_ref, dp_ref = series.dipole_series(2.0, eps_ratio, m, 2 * n_terms)
    assert abs(p - p_ref) < 1e-12
    assert abs(dp - dp_ref) < 1e-9 * abs(dp_ref)
    p_short, _ = series.dipole_series(2.0, eps_ratio, m, n_terms // 4)
    assert abs(p_short - p_ref) > 1e-9  # the rule did need those multipoles
