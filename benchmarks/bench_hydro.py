"""Benchmark of ersim.hydro.solve: wall time per solve in the paper's monolayer at area fraction 0.4 with shear.

Run: ``python -m benchmarks.bench_hydro [--repeats R] [--sizes 25 49 100 400] [--blas-threads T] [--cold]``.
For each N it prints the best and median time per solve() (random non-overlapping monolayer, square cell with strain
0.3, sheets 16a apart, shear_rate 1, random in-plane forces and torques, lubrication on) split into the
pair search and mobility build, the lubrication corrections and the dense LAPACK work (inversion of M_inf
and the Cholesky solve), with the Ewald parameter, the close-pair count and the reduced system size. The
first call (numba compilation, or loading its cache, plus the two-sphere table) is timed apart; ``--cold``
compiles into a fresh numba cache so that the first call is the real compilation time.
BLAS threads default to 1 (set before numpy loads): on a busy 2-core machine threaded BLAS on these small
matrices is several times slower. Performance target: N = 25 under 5 ms per solve.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time


def run(sizes=(25, 49, 100, 400), repeats: int = 20, seed: int = 1) -> list[dict]:
    """Time solve() for each N in ``sizes``; returns one dict of timings [ms] per N (best and medians)."""
    import numpy as np

    from ersim.geometry import monolayer_lattice, random_monolayer
    from ersim.hydro import solve
    from ersim.hydro.mobility import default_ewald_parameter
    from ersim.hydro.pair_resistance import LUBRICATION_CUTOFF, close_pairs

    start = time.perf_counter()
    lattice = monolayer_lattice(4, 0.4)
    solve(random_monolayer(4, lattice, seed=seed), lattice, shear_rate=1.0)
    print(f"first call (numba compilation or cache load, two-sphere table): {time.perf_counter() - start:.2f} s")
    header = (
        f"{'N':>5} {'best ms':>8} {'median':>8} | {'build':>8} {'lubric':>8} {'solve':>8} (median ms) "
        f"{'xi':>6} {'pairs':>6} {'unknowns':>8}"
    )
    print(header)
    rows = []
    rng = np.random.default_rng(seed)
    for n in sizes:
        lattice = monolayer_lattice(n, 0.4, strain=0.3)
        positions = random_monolayer(n, lattice, seed=seed)
        forces = np.column_stack([rng.normal(size=(n, 2)), np.zeros(n)])
        torques = np.column_stack([np.zeros((n, 2)), rng.normal(size=n)])
        solve(positions, lattice, forces, torques, shear_rate=1.0)  # warm caches for this cell
        reps = repeats if n <= 100 else max(3, repeats // 5)
        totals, parts = [], []
        for _ in range(reps):
            t0 = time.perf_counter()
            out = solve(positions, lattice, forces, torques, shear_rate=1.0)
            totals.append(time.perf_counter() - t0)
            parts.append([out.timings["mobility"], out.timings["lubrication"], out.timings["solve"]])
        med = np.median(np.array(parts), axis=0) * 1e3
        row = {
            "n": n,
            "best_ms": float(np.min(totals) * 1e3),
            "total_ms": float(np.median(totals) * 1e3),
            "build_ms": float(med[0]),
            "lubrication_ms": float(med[1]),
            "solve_ms": float(med[2]),
            "xi": default_ewald_parameter(lattice, n, True),
            "pairs": len(close_pairs(positions, lattice, LUBRICATION_CUTOFF)[0]),
            "unknowns": 6 * n,
        }
        rows.append(row)
        print(
            f"{n:>5} {row['best_ms']:>8.2f} {row['total_ms']:>8.2f} | {row['build_ms']:>8.2f} "
            f"{row['lubrication_ms']:>8.2f} {row['solve_ms']:>8.2f} {'':11} {row['xi']:>6.3f} {row['pairs']:>6} "
            f"{row['unknowns']:>8}"
        )
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[25, 49, 100, 400])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--blas-threads", type=int, default=1)
    parser.add_argument("--cold", action="store_true", help="compile into a fresh numba cache directory")
    args = parser.parse_args(argv)
    if "numpy" in sys.modules:
        print("note: numpy already imported; --blas-threads may not take effect")
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.blas_threads)
    if args.cold:
        os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="ersim-numba-")
    run(tuple(args.sizes), args.repeats)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
