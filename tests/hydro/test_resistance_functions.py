"""Two-sphere resistance scalars (ersim.hydro.resistance_functions) against independent facts.

References used as independent checks:
* Stimson & Jeffery 1926 (Proc. R. Soc. A 111, 110) and Brenner 1961 / Maude 1961 (Chem. Eng. Sci. 16, 242;
  Br. J. Appl. Phys. 12, 293): exact bispherical-coordinate drag of two equal spheres moving along their
  line of centres with equal (X11A + X12A) and opposite (X11A - X12A) velocities.
* Jeffery 1915 (Proc. Lond. Math. Soc. 14, 327): exact torsion problem, X11C and X12C.
* Jeffrey & Onishi 1984 (J. Fluid Mech. 139, 261), Section 3: near-contact constant of X11A for equal
  spheres, 0.9954 (four digits as printed).
* shared/reference/two_sphere_resistance_visible.csv (Pecnut/stokesian-dynamics tables: Lamb's-method
  mid-field, Townsend 2023 near-field forms at s <= 2.02).
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
import pytest

from ersim.hydro import resistance_functions as rf
from ersim.hydro import resistance_scalars

# Rows of shared/reference/two_sphere_resistance_visible.csv (equal spheres, JO/J92 normalisation; source:
# Pecnut/stokesian-dynamics tables, MIT licence), copied here so that the test does not depend on /work/shared.
REFERENCE_CSV = """\
name,s2.0002,s2.005,s2.02,s2.05,s2.2,s2.3,s2.7,s3.5,s4.5
X11A,1252.91183,52.1882502,14.3777201,6.67965088,2.64104859,2.14662002,1.52605113,1.23767225,1.12811192
X12A,-1252.26657,-51.5429845,-13.7324544,-6.03161686,-1.9844942,-1.48451322,-0.842707119,-0.516236184,-0.367308186
Y11A,2.41784931,1.88137001,1.65032095,1.5031168,1.28803765,1.23065676,1.12680241,1.06053357,1.03270416
Y12A,-1.69318421,-1.15670491,-0.925655847,-0.774182446,-0.546750955,-0.481539733,-0.349650591,-0.241145882,-0.178152677
Y11B,-1.89059165,-1.08897122,-0.748866235,-0.54318957,-0.261871657,-0.194738541,-0.0872535064,-0.0321572349,-0.0137798136
Y12B,2.12788855,1.32626811,0.986163127,0.773049775,0.470734368,0.390725969,0.240321441,0.130820004,0.0766398449
X11C,1.05158686,1.04848834,1.04201973,1.0362284,1.01876447,1.01312679,1.00404833,1.000703,1.00014021
X12C,-0.150044183,-0.146945665,-0.140477055,-0.129597536,-0.0983002797,-0.0845876702,-0.0511510641,-0.0233452942,-0.0109757426
Y11C,2.4065931,1.76747811,1.49994803,1.34305909,1.13980694,1.09559483,1.03266449,1.00808186,1.00244206
Y12C,0.398501306,0.23909438,0.172988093,0.131261868,0.0742610043,0.0592549955,0.0312972618,0.0129890443,0.00583295327
X11G,1877.4057,76.3245063,19.6174438,8.09106562,2.09086839,1.37682927,0.522746798,0.177948876,0.0734336915
X12G,-1877.6794,-76.5982089,-19.8911464,-8.36148633,-2.35089415,-1.62986529,-0.747714592,-0.350474373,-0.196474324
Y11G,0.923598231,0.522788012,0.352735521,0.250597799,0.111592065,0.0790642482,0.0290555444,0.00713834401,0.00194421923
Y12G,-0.962255017,-0.561444798,-0.391392308,-0.287183659,-0.142550244,-0.106722801,-0.0467228297,-0.014890639,-0.00520172599
Y11H,0.139034943,0.0602610357,0.0291484745,0.0131997134,-0.0019043487,-0.00329176729,-0.00251479789,-0.000698242933,-0.000168403608
Y12H,0.822525274,0.502038222,0.366332597,0.280553957,0.159204689,0.12715301,0.0683230386,0.0296553363,0.0137844337
X11M,751.866836,31.4354128,8.7547871,4.14805921,1.75869504,1.47848389,1.15396547,1.03896541,1.01199179
X12M,751.004697,30.5745131,7.89647486,3.28852423,0.897851528,0.613929471,0.268040922,0.111120503,0.0523773982
Y11M,1.90677325,1.52107332,1.35589787,1.25504071,1.11444484,1.08057158,1.02782969,1.00569559,1.00124353
Y12M,0.0481613637,-0.0451031297,-0.0797990106,-0.095631898,-0.10165231,-0.097043718,-0.0752354761,-0.0434425329,-0.0231352759
Z11M,1.02496924,1.02311013,1.01922897,1.01626618,1.00747943,1.00491701,1.00123785,1.00014824,1.00001939
Z12M,-0.0721828995,-0.0703237884,-0.0664426229,-0.0591351914,-0.0394784054,-0.0313025488,-0.0139376765,-0.00380753798,-0.00108382797
"""

ZETA3 = 1.2020569031595942854


def _csv_table():
    rows = list(csv.reader(io.StringIO(REFERENCE_CSV)))
    s = np.array([float(col[1:]) for col in rows[0][1:]])
    return s, {row[0]: np.array([float(v) for v in row[1:]]) for row in rows[1:]}


def _bispherical_axisymmetric(s: float) -> tuple[float, float]:
    """(X11A + X12A, X11A - X12A) from Stimson & Jeffery 1926 and Brenner 1961, cosh(alpha) = s/2."""
    alpha = math.acosh(s / 2.0)
    n = np.arange(1.0, int(800.0 / alpha) + 2.0)
    n = n[(2.0 * n + 1.0) * alpha < 700.0]
    weight = n * (n + 1.0) / ((2.0 * n - 1.0) * (2.0 * n + 3.0))
    sh, sh2 = math.sinh(alpha), math.sinh(2.0 * alpha)
    same = 1.0 - (4.0 * np.sinh((n + 0.5) * alpha) ** 2 - (2.0 * n + 1.0) ** 2 * sh**2) / (
        2.0 * np.sinh((2.0 * n + 1.0) * alpha) + (2.0 * n + 1.0) * sh2
    )
    opposite = (4.0 * np.cosh((n + 0.5) * alpha) ** 2 + (2.0 * n + 1.0) ** 2 * sh**2) / (
        2.0 * np.sinh((2.0 * n + 1.0) * alpha) - (2.0 * n + 1.0) * sh2
    ) - 1.0
    prefactor = 4.0 / 3.0 * sh
    return prefactor * float(np.sum(weight * same)), prefactor * float(np.sum(weight * opposite))


def _jeffery_torsion(s: float) -> tuple[float, float]:
    """(X11C, X12C) = sinh^3(alpha) (sum_{n odd}, -sum_{n even}) csch^3(n alpha) (Jeffery 1915)."""
    alpha = math.acosh(s / 2.0)
    n = np.arange(1, int(60.0 / alpha) + 2)
    terms = (math.sinh(alpha) / np.sinh(n * alpha)) ** 3
    return float(terms[0::2].sum()), float(-terms[1::2].sum())


@pytest.fixture(scope="module")
def csv_reference():
    return _csv_table()


def test_csv_agreement_moderate_gaps(csv_reference):
    # s >= 2.5: 1e-6 relative or 1e-8 absolute (the CSV claims ~1e-8 agreement with the recurrences there)
    s, ref = csv_reference
    sel = s >= 2.5
    tab, exact = resistance_scalars(s[sel]), rf.exact_resistance_scalars(s[sel])
    for name in rf.SCALAR_NAMES:
        for values in (tab[name], exact[name]):
            assert np.all(np.abs(values - ref[name][sel]) <= 1e-6 * np.abs(ref[name][sel]) + 1e-8), name


def test_csv_agreement_close_gaps(csv_reference):
    # 2.05 <= s <= 2.3 (the CSV's Lamb's-method data near its lower limit, s' >= 2.014): the CSV's own X^A
    # there is off by up to 1.6e-6 (relative) from the exact bispherical result, and Z^M differs from the
    # recurrences by up to 8e-5 (absolute); tolerance 1e-4 absolute + 1e-5 relative.
    s, ref = csv_reference
    sel = (s >= 2.05) & (s < 2.5)
    tab = resistance_scalars(s[sel])
    for name in rf.SCALAR_NAMES:
        assert np.all(np.abs(tab[name] - ref[name][sel]) <= 1e-4 + 1e-5 * np.abs(ref[name][sel])), name
    # all but Z^M agree to 1e-5 absolute + 1e-5 relative
    for name in rf.SCALAR_NAMES[:-2]:
        assert np.all(np.abs(tab[name] - ref[name][sel]) <= 1e-5 + 1e-5 * np.abs(ref[name][sel])), name


def test_csv_near_contact_forms(csv_reference):
    # s = 2.0002, 2.005, 2.02: the CSV holds Townsend's four-term near-contact forms, whose O(1) constants
    # sum the remainder series only to m = 100 (Pecnut's code): our constants (summed to m = 200) differ
    # by up to 5.2e-4 (X11M), as much as our own partial sums to m = 100 and 200 differ.
    s, ref = csv_reference
    sel = s < 2.03
    near = rf.near_contact_form(s[sel])
    for name in rf.SCALAR_NAMES:
        assert np.all(np.abs(near[name] - ref[name][sel]) <= 6e-4 + 1e-5 * np.abs(ref[name][sel])), name
    # our constants' own truncation: partial sums from m = 150 on stay within 2e-4 of the final value
    for name, r in rf._remainder_coefficients().items():
        partial = np.cumsum(r)
        assert np.max(np.abs(partial[150:] - partial[-1])) < 2e-4, name
    # the full functions differ from those forms by O(xi): at xi = 2e-4 by < 1e-3 relative or 1e-4 absolute
    full = resistance_scalars(s[0])
    for name in rf.SCALAR_NAMES:
        assert abs(full[name] - ref[name][0]) <= 1e-3 * abs(ref[name][0]) + 1e-4, name


@pytest.mark.parametrize(
    "s", [2.0 + 2e-6, 2.0 + 1e-5, 2.0001, 2.001, 2.005, 2.02, 2.05, 2.1, 2.2, 2.45, 2.55, 3.0, 5.0, 9.9, 10.1, 30.0]
)
def test_axisymmetric_exact_bispherical(s):
    same, opposite = _bispherical_axisymmetric(s)
    for values in (resistance_scalars(s), rf.exact_resistance_scalars(s)):
        values = {k: float(v) for k, v in values.items()}
        if s >= 2.1:
            assert values["X11A"] + values["X12A"] == pytest.approx(same, rel=1e-9)
            assert values["X11A"] - values["X12A"] == pytest.approx(opposite, rel=1e-9)
        else:  # truncation of the remainder series at order 200 leaves ~6e-6 absolute
            assert values["X11A"] + values["X12A"] == pytest.approx(same, abs=1e-5)
            assert values["X11A"] - values["X12A"] == pytest.approx(opposite, abs=2e-5, rel=1e-8)


@pytest.mark.parametrize("s", [2.0 + 1e-5, 2.001, 2.02, 2.1, 2.3, 3.0, 6.0, 12.0])
def test_torsion_exact(s):
    x11c, x12c = _jeffery_torsion(s)
    values = resistance_scalars(s)
    tol = 1e-9 if s >= 2.1 else 3e-5
    assert values["X11C"] == pytest.approx(x11c, abs=tol)
    assert values["X12C"] == pytest.approx(x12c, abs=tol)


def test_near_contact_constants_published():
    constants = rf.near_contact_constants()
    assert constants["X11C"] == pytest.approx(7.0 * ZETA3 / 8.0, abs=3e-5)  # exact contact value
    assert constants["X12C"] == pytest.approx(-ZETA3 / 8.0, abs=3e-5)
    assert constants["X11A"] == pytest.approx(0.9954, abs=6e-5)  # Jeffrey & Onishi 1984, lambda = 1
    # touching spheres moving together along their line of centres: drag factor 0.645 (Stimson & Jeffery
    # 1926); the exact sum at xi = 1e-6 gives 0.6451415 (X11A + X12A has no singular or xi ln xi terms)
    same, _ = _bispherical_axisymmetric(2.0 + 1e-6)
    assert constants["X11A"] + constants["X12A"] == pytest.approx(0.645, abs=5e-4)
    assert constants["X11A"] + constants["X12A"] == pytest.approx(same, abs=1e-5)


def test_lubrication_law_along_line_of_centres():
    # Two spheres pushed together by equal and opposite forces F (units 6 pi eta a): each moves at
    # U = F / (X11A - X12A), so U_rel = 2F / (X11A - X12A) -> 4 F xi as xi -> 0 (X11A - X12A ~ 1/(2 xi)).
    xi = np.array([1e-6, 1e-5, 1e-4, 1e-3])
    values = resistance_scalars(2.0 + xi)
    u_rel = 2.0 / (values["X11A"] - values["X12A"])
    ratio = u_rel / xi
    # next corrections: 4 / (1 + 0.9 xi ln(1/xi) + 2.69 xi) (X11A - X12A = 1/(2 xi) + 0.45 ln(1/xi) + 1.346)
    assert np.all(np.abs(ratio - 4.0) <= 4.0 * (xi * np.log(1.0 / xi) + 3.0 * xi))
    assert np.all(np.diff(ratio) < 0.0)  # approaches 4 from below
    slope = np.diff(np.log(u_rel)) / np.diff(np.log(xi))
    assert np.all(np.abs(slope - 1.0) < 1e-2)
    # X11A alone ~ 1/(4 xi) (next terms (9/40) ln(1/xi) + 0.995 relative to it)
    assert np.all(np.abs(values["X11A"] * 4.0 * xi - 1.0) <= 4.0 * xi * (np.log(1.0 / xi) + 2.0))


def test_near_contact_form_is_the_limit():
    # F - (g1/xi + g2 ln(1/xi) + A + g3 xi ln(1/xi)) must be O(xi): fitting (F - form)/xi = a + b ln(1/xi)
    # on xi = 1e-2 ... 1e-3 leaves |b| < 0.005 (measured <= 0.002), i.e. the series confirm the published
    # g3 (0.03 ... 0.2 in size) to that accuracy, and |F - form| stays below 1 * xi.
    xi = np.array([1e-2, 3e-3, 1e-3])
    full, near = rf.exact_resistance_scalars(2.0 + xi), rf.near_contact_form(2.0 + xi)
    for name in rf.SCALAR_NAMES:
        diff = full[name] - near[name]
        assert np.all(np.abs(diff) <= 1.0 * xi), name
        slope = np.polyfit(np.log(1.0 / xi), diff / xi, 1)[0]
        assert abs(slope) < 5e-3, name


def test_remainder_coefficients_decay():
    # After subtracting the near-contact singularities the series coefficients must vanish faster than
    # 1/m: a wrong g1 (1/xi) leaves O(1), a wrong g2 (ln) O(1/m) remainders.
    m = np.arange(rf.SERIES_ORDER + 1)
    for name, r in rf._remainder_coefficients().items():
        tail = slice(150, None)
        assert np.max(np.abs(r[tail]) * m[tail]) < 1e-2, name


# leading large-s laws: coefficient c and power p with F - F(inf) ~ c s^-p.  Classical single reflections
# (Stokeslet, rotlet and stresslet fields with Faxen laws) give X12A, Y12A, Y12B, X12C, Y12C, X12G, X12M,
# X11A, Y11A; the rest are the recurrences' first terms.
LEADING = {
    "X11A": (9 / 4, 2),
    "X12A": (-3 / 2, 1),
    "Y11A": (9 / 16, 2),
    "Y12A": (-3 / 4, 1),
    "Y11B": (-9 / 8, 3),
    "Y12B": (3 / 2, 2),
    "X11C": (1.0, 6),
    "X12C": (-1.0, 3),
    "Y11C": (3 / 4, 4),
    "Y12C": (1 / 2, 3),
    "X11G": (45 / 8, 3),
    "X12G": (-15 / 4, 2),
    "Y11G": (27 / 8, 5),
    "Y12G": (-2.0, 4),
    "Y11H": (-3 / 2, 6),
    "Y12H": (5 / 4, 3),
    "X11M": (15 / 4, 4),
    "X12M": (5.0, 3),
    "Y11M": (10.0, 6),
    "Y12M": (-5 / 2, 3),
    "Z11M": (25 / 8, 8),
    "Z12M": (-2.0, 5),
}


def test_large_s_limits():
    s = np.array([20.0, 40.0])
    values = resistance_scalars(s)
    for name, (coefficient, power) in LEADING.items():
        limit = 1.0 if name in ("X11A", "Y11A", "X11C", "Y11C", "X11M", "Y11M", "Z11M") else 0.0
        scaled = (values[name] - limit) * s**power
        for sk, value in zip(s, scaled):  # next terms are down by < 4 s^-2
            assert value == pytest.approx(coefficient, rel=8.0 / sk**2 + 1e-3), name
    far = resistance_scalars(1e6)
    assert far["X11A"] == pytest.approx(1.0, abs=1e-11)
    assert far["X12A"] == pytest.approx(-1.5e-6, rel=1e-9)


def test_series_and_subtracted_forms_agree_in_overlap():
    # between 2.25 and 3 both the plain series and the singularity-subtracted form converge
    s = np.linspace(2.25, 3.0, 16)
    plain = rf.far_field_series(s)
    u = 2.0 / s
    remainders = rf._remainder_coefficients()
    for name in rf.SCALAR_NAMES:
        subtracted = rf._singular_closed_form(name, s - 2.0) + rf._horner(remainders[name], u)
        scale = np.maximum(np.abs(plain[name]), 1.0)
        assert np.all(np.abs(plain[name] - subtracted) <= 1e-10 * scale), name


def test_joined_function_is_smooth():
    # no jump at the join of plain and subtracted series, at the table's ends (S_MAX, XI_MIN), and no kink
    # at the join: fourth differences stay at the f h^4 level (a slope jump d would add ~d h)
    eps = 1e-12
    for s0 in (rf.JOIN_S, rf.S_MAX):
        lo, hi = resistance_scalars(s0 - eps), resistance_scalars(s0 + eps)
        for name in rf.SCALAR_NAMES:
            assert abs(hi[name] - lo[name]) <= 1e-9 * max(1.0, abs(lo[name])), (name, s0)
    exact_lo, exact_hi = rf.exact_resistance_scalars(rf.JOIN_S - eps), rf.exact_resistance_scalars(rf.JOIN_S + eps)
    for name in rf.SCALAR_NAMES:
        assert abs(exact_hi[name] - exact_lo[name]) <= 1e-11, name
    s_contact = 2.0 + rf.XI_MIN
    lo, hi = resistance_scalars(s_contact * (1 - 1e-15)), resistance_scalars(s_contact + 1e-12)
    for name in rf.SCALAR_NAMES:
        assert abs(hi[name] - lo[name]) <= 1e-5 * max(1.0, abs(lo[name])), name
    h = 1e-3
    s = rf.JOIN_S + h * np.arange(-3.5, 4.0)
    values = rf.exact_resistance_scalars(s)
    for name in rf.SCALAR_NAMES:
        fourth = np.diff(values[name], 4)
        assert np.max(np.abs(fourth)) <= 1e-9 * max(1.0, np.abs(values[name]).max()), name


def test_interpolation_error_against_direct_evaluation():
    # worst case at the midpoints of the table's intervals (measured: 2e-8 relative for s >= 2.5,
    # 4e-10 relative below, where values are large)
    log_xi = np.linspace(math.log(rf.XI_MIN), math.log(rf.S_MAX - 2.0), rf.TABLE_NODES)
    s = 2.0 + np.exp(0.5 * (log_xi[1:] + log_xi[:-1]))
    tab, exact = resistance_scalars(s), rf.exact_resistance_scalars(s)
    far = s >= 2.5
    for name in rf.SCALAR_NAMES:
        err = np.abs(tab[name] - exact[name])
        assert np.all(err[far] <= 1e-7 * np.abs(exact[name][far]) + 1e-10), name
        assert np.all(err[~far] <= 1e-8 * np.abs(exact[name][~far]) + 1e-9), name


def test_symmetry_of_scalars_and_positivity():
    # the resistance of the pair along the line of centres is positive definite: X11A > |X12A|,
    # X11C > |X12C|, Y11A > |Y12A|, and X11M > 0 everywhere
    s = 2.0 + np.logspace(-6, 1.5, 200)
    v = resistance_scalars(s)
    assert np.all(v["X11A"] > np.abs(v["X12A"]))
    assert np.all(v["Y11A"] > np.abs(v["Y12A"]))
    assert np.all(v["X11C"] > np.abs(v["X12C"]))
    assert np.all(v["Y11C"] > np.abs(v["Y12C"]))
    assert np.all(v["X11M"] > 0.0)


@pytest.mark.parametrize("bad", [2.0, 1.5, -3.0, float("nan"), float("inf"), [3.0, 2.0]])
def test_validation(bad):
    with pytest.raises(ValueError, match="s = r/a must be"):
        resistance_scalars(bad)


def test_scalar_and_array_shapes():
    single = resistance_scalars(3.0)
    assert set(single) == set(rf.SCALAR_NAMES) and all(isinstance(v, float) for v in single.values())
    grid = resistance_scalars(np.full((3, 4), 3.0))
    assert all(v.shape == (3, 4) for v in grid.values())
    assert grid["Y12M"][2, 3] == single["Y12M"]


def test_cached_table_file_reloads_to_the_same_values():
    # timings of the evaluation and of the load: benchmarks/bench_resistance_table.py
    rng = np.random.default_rng(1)
    s = 2.0 + 10.0 ** rng.uniform(-7.0, 1.5, 10_000)
    values = resistance_scalars(s)
    path = rf.table_path()
    assert path.exists()
    with np.load(path) as data:
        reloaded = rf._Table({key: data[key] for key in data.files}).evaluate(s)
    np.testing.assert_array_equal(reloaded, np.column_stack([values[name] for name in rf.SCALAR_NAMES]))


@pytest.mark.slow  # the recurrences and the table from nothing: about 6 s on an idle core
def test_table_builds_from_scratch_in_an_empty_cache(tmp_path, monkeypatch):
    # CI starts with an empty cache (time of the build: benchmarks/bench_resistance_table.py)
    monkeypatch.setenv("ERSIM_CACHE_DIR", str(tmp_path))
    rf._series_u_coefficients.cache_clear()
    rf._remainder_coefficients.cache_clear()
    rf._near_contact_constants.cache_clear()
    rf._table.cache_clear()
    try:
        value = resistance_scalars(2.7)
        assert rf.table_path().parent == tmp_path and rf.table_path().exists()
    finally:
        rf._table.cache_clear()
    assert value["X11A"] == pytest.approx(1.52605113, rel=1e-8)  # CSV, s = 2.7


def test_unwritable_cache_only_warns(monkeypatch):
    monkeypatch.setattr(rf, "table_path", lambda: Path("/nonexistent-ersim-dir/table.npz"))
    rf._table.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="could not cache"):
            value = resistance_scalars(3.5)
    finally:
        rf._table.cache_clear()
    assert value["X11A"] == pytest.approx(1.23767225, rel=1e-8)  # CSV, s = 3.5


# --- the pair's grand resistance matrix, assembled exactly as the module docstring prescribes ---------

_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def _traceless_basis() -> np.ndarray:
    """Five orthonormal (Frobenius) symmetric traceless 3x3 tensors."""
    basis = [np.diag([1.0, -1.0, 0.0]) / math.sqrt(2.0), np.diag([1.0, 1.0, -2.0]) / math.sqrt(6.0)]
    for i, j in ((0, 1), (0, 2), (1, 2)):
        m = np.zeros((3, 3))
        m[i, j] = m[j, i] = 1.0 / math.sqrt(2.0)
        basis.append(m)
    return np.array(basis)


def _pair_tensors(values, d, block):
    """Dimensional A, B, C, G, H, M (eta = a = 1) of ``block`` in "11", "12", "21", "22"."""
    eye = np.eye(3)
    dd = np.outer(d, d)
    source = {"11": "11", "12": "12", "21": "12", "22": "11"}[block]
    odd_sign = 1.0 if block in ("11", "12") else -1.0  # B, G: odd in d, flip under 1 <-> 2
    v = {name[0] + name[3]: values[name[0] + source + name[3]] for name in rf.SCALAR_NAMES if name[1:3] == "11"}
    d0 = 1.5 * np.einsum("ij,kl->ijkl", dd - eye / 3, dd - eye / 3)
    mixed = (
        np.einsum("i,jl,k->ijkl", d, eye, d)
        + np.einsum("j,il,k->ijkl", d, eye, d)
        + np.einsum("i,jk,l->ijkl", d, eye, d)
        + np.einsum("j,ik,l->ijkl", d, eye, d)
    )
    dddd = np.einsum("i,j,k,l->ijkl", d, d, d, d)
    d1 = 0.5 * (mixed - 4.0 * dddd)
    d2 = 0.5 * (
        np.einsum("ik,jl->ijkl", eye, eye)
        + np.einsum("jk,il->ijkl", eye, eye)
        - np.einsum("ij,kl->ijkl", eye, eye)
        + np.einsum("ij,kl->ijkl", dd, eye)
        + np.einsum("ij,kl->ijkl", eye, dd)
        - mixed
        + dddd
    )
    g_y = np.einsum("i,jk->ijk", d, eye) + np.einsum("j,ik->ijk", d, eye) - 2.0 * np.einsum("i,j,k->ijk", d, d, d)
    h_y = np.einsum("ikl,l,j->ijk", _LEVI_CIVITA, d, d) + np.einsum("jkl,l,i->ijk", _LEVI_CIVITA, d, d)
    return {
        "A": 6 * np.pi * (v["XA"] * dd + v["YA"] * (eye - dd)),
        "B": 4 * np.pi * odd_sign * v["YB"] * np.einsum("ijk,k->ij", _LEVI_CIVITA, d),
        "C": 8 * np.pi * (v["XC"] * dd + v["YC"] * (eye - dd)),
        "G": 4 * np.pi * odd_sign * (v["XG"] * np.einsum("ij,k->ijk", dd - eye / 3, d) + v["YG"] * g_y),
        "H": 8 * np.pi * v["YH"] * h_y,
        "M": 20 * np.pi / 3 * (v["XM"] * d0 + v["YM"] * d1 + v["ZM"] * d2),
    }


def _grand_resistance(values, d):
    """22x22 matrix mapping (U1, U2, Omega1, Omega2, -E1, -E2) to (F1, F2, T1, T2, S1, S2)."""
    basis = _traceless_basis()
    rows = {
        "U": lambda a: slice(3 * a, 3 * a + 3),
        "W": lambda a: slice(6 + 3 * a, 9 + 3 * a),
        "S": lambda a: slice(12 + 5 * a, 17 + 5 * a),
    }
    U, W, S = rows["U"], rows["W"], rows["S"]
    R = np.zeros((22, 22))
    for a in range(2):
        for b in range(2):
            t = _pair_tensors(values, d, f"{a + 1}{b + 1}")
            R[U(a), U(b)] = t["A"]
            R[W(a), U(b)] = t["B"]
            R[W(a), W(b)] = t["C"]
            R[S(a), U(b)] = np.einsum("pij,ijk->pk", basis, t["G"])
            R[S(a), W(b)] = np.einsum("pij,ijk->pk", basis, t["H"])
            R[S(a), S(b)] = np.einsum("pij,ijkl,qkl->pq", basis, t["M"], basis)
    for a in range(2):  # transposed couplings: Bt^(ab)_ij = B^(ba)_ji etc.
        for b in range(2):
            R[U(a), W(b)] = R[W(b), U(a)].T
            R[U(a), S(b)] = R[S(b), U(a)].T
            R[W(a), S(b)] = R[S(b), W(a)].T
    return R


_D = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])


@pytest.mark.parametrize("s", [2.0001, 2.01, 2.2, 3.0, 10.0, 50.0])
def test_grand_resistance_symmetric_positive_definite(s):
    # energy dissipation is positive for every rigid-body-plus-strain motion of the two surfaces
    R = _grand_resistance(resistance_scalars(s), _D)
    assert np.max(np.abs(R - R.T)) <= 1e-12 * np.max(np.abs(R))
    assert np.linalg.eigvalsh(R).min() > 5.0


def test_positive_definiteness_detects_sign_errors():
    # a flipped coupling sign near contact makes the matrix indefinite, so the test above can fail
    for name in ("Y12B", "X12G", "Y12H", "X12M"):
        values = dict(resistance_scalars(2.0001))
        values[name] = -values[name]
        assert np.linalg.eigvalsh(_grand_resistance(values, _D)).min() < 0.0, name


def test_rigid_doublet_has_finite_dissipation_at_contact():
    # a touching pair moving as one rigid body has no lubrication singularity: the 1/xi and ln(1/xi) terms
    # of A, B, C cancel; orbiting without spin (relative sliding at the contact) grows like ln(1/xi)
    axis = np.cross(_D, [1.0, 0.0, 0.0])
    axis /= np.linalg.norm(axis)
    dissipation = {"rotation": [], "sliding": []}
    xis = np.array([1e-4, 1e-5, 1e-6])
    for xi in xis:
        s = 2.0 + xi
        R = _grand_resistance(resistance_scalars(s), _D)
        orbit = np.concatenate([np.cross(axis, -s / 2 * _D), np.cross(axis, s / 2 * _D)])
        rigid = np.concatenate([orbit, axis, axis, np.zeros(10)])
        sliding = np.concatenate([orbit, np.zeros(16)])
        dissipation["rotation"].append(rigid @ R @ rigid)
        dissipation["sliding"].append(sliding @ R @ sliding)
    assert np.ptp(dissipation["rotation"]) < 1e-3 * dissipation["rotation"][0]
    growth = np.diff(dissipation["sliding"]) / math.log(10.0)
    # sliding: 2 |U|^2 6 pi (Y11A - Y12A) with |U| = s/2 ~ 1 and Y11A - Y12A ~ (1/3) ln(1/xi): 4 pi per e-fold
    assert growth == pytest.approx(4.0 * np.pi, rel=0.02)
