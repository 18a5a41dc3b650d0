"""Truncation / convergence study of the two-sphere twin-multipole solution (prints tables).

Usage: python -m benchmarks.two_sphere_convergence  (or python benchmarks/two_sphere_convergence.py)

1. p_par (each sphere's dipole, field along the line of centres, units 4 pi eps a^3 beta E) against the number
   of multipoles L at s = r/a = 2, 2.01, 2.2 for eps_p/eps = 2, 4, 10, 40.
2. The truncation rule of ersim.electro._two_sphere_series.converged_dipole: the L it picks and the error it
   leaves, measured against a solve with twice as many multipoles.
3. Table build time, lookup time for 10^3 pairs, and interpolation error of the cached table against the
   direct series.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time

import numpy as np

if __package__ in (None, ""):
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from ersim.electro import _two_sphere_series as series
from ersim.electro import two_sphere as ts
from ersim.runtime import single_threaded_blas

EPS_RATIOS = (2.0, 4.0, 10.0, 40.0)
SEPARATIONS = (2.0, 2.01, 2.2)
N_TERMS = (10, 25, 50, 100, 200, 400, 800, 1600)


def truncation_table() -> None:
    print("1. p_par against the number of multipoles L")
    print(f"{'eps':>5} {'s':>5} " + " ".join(f"{'L=' + str(n):>15}" for n in N_TERMS))
    with single_threaded_blas():
        for eps_ratio in EPS_RATIOS:
            for s in SEPARATIONS:
                values = [series.dipole_series(s, eps_ratio, 0, n)[0] for n in N_TERMS]
                print(f"{eps_ratio:5g} {s:5g} " + " ".join(f"{v:15.12f}" for v in values))
    print()


def rule_table() -> None:
    print(
        f"2. truncation rule (L grows x1.5 until |dp| <= {series.P_TOL:.0e} and "
        f"|d(dp/ds)| <= {series.DP_TOL:.0e} max(1,|dp/ds|));"
    )
    print("   error = difference from a solve with 2 L multipoles")
    print(
        f"{'eps':>5} {'s':>5} {'m':>2} {'L':>5} {'p':>16} {'dp/ds':>16} {'|err p|':>9} {'rel err dp':>10} {'time s':>7}"
    )
    with single_threaded_blas():
        for eps_ratio in EPS_RATIOS:
            for s in SEPARATIONS:
                for m in (0, 1):
                    start = time.perf_counter()
                    p, dp, n_terms = series.converged_dipole(s, eps_ratio, m)
                    elapsed = time.perf_counter() - start
                    p_ref, dp_ref = series.dipole_series(s, eps_ratio, m, 2 * n_terms)
                    print(
                        f"{eps_ratio:5g} {s:5g} {m:2d} {n_terms:5d} {p:16.12f} {dp:16.10f} "
                        f"{abs(p - p_ref):9.1e} {abs(dp - dp_ref) / max(1.0, abs(dp_ref)):10.1e} {elapsed:7.3f}"
                    )
    print()


def table_performance() -> None:
    print("3. cached table: build time (empty cache), lookup of 1000 pairs, interpolation error vs direct series")
    print(f"{'eps':>6} {'build s':>8} {'max L':>6} {'lookup us':>10} {'max |dp|':>9} {'max rel d(dp/ds)':>17}")
    rng = np.random.default_rng(3)
    s_lookup = rng.uniform(2.0, 4.0, 1000)
    s_check = 2.0 + np.exp(rng.uniform(np.log(1e-6), np.log(60.0), 40))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["ERSIM_CACHE_DIR"] = tmp
        for eps_ratio in (0.1, 0.25) + EPS_RATIOS:
            ts._TABLES.pop(eps_ratio, None)
            start = time.perf_counter()
            table = ts._table(eps_ratio)
            build = time.perf_counter() - start
            ts.pair_dipole_response(s_lookup, eps_ratio)
            start = time.perf_counter()
            for _ in range(200):
                ts.pair_dipole_response(s_lookup, eps_ratio)
            lookup = (time.perf_counter() - start) / 200 * 1e6
            looked_up = np.array(ts.pair_dipole_response(s_check, eps_ratio)).T
            direct = np.array([ts.pair_dipole_response_series(x, eps_ratio)[:4] for x in s_check])
            err_p = np.abs(looked_up[:, :2] - direct[:, :2]).max()
            err_dp = (np.abs(looked_up[:, 2:] - direct[:, 2:]) / np.maximum(1.0, np.abs(direct[:, 2:]))).max()
            print(f"{eps_ratio:6g} {build:8.2f} {table.n_terms.max():6d} {lookup:10.1f} {err_p:9.1e} {err_dp:17.1e}")


if __name__ == "__main__":
    truncation_table()
    rule_table()
    table_performance()
