"""Benchmark of ersim.electro.evaluate: wall time per call in the paper's monolayer at area fraction 0.4.

Run: ``python -m benchmarks.bench_electro [--repeats R] [--sizes 25 49 100 400]``. For each N it prints the
best and median time of evaluate() (eps_p/eps = 4, field along y, random non-overlapping monolayer in a
square cell with strain 0.3) with the near field off and on, the Ewald splitting parameter, the number of
wave vectors and the near-field pair count. "fixed cell" repeats one lattice (its Ewald setup is cached);
"shearing cell" changes the strain by 1e-6 per call, as a sheared run does. The first call (numba
compilation or cache load, two-sphere table load) is timed apart. Performance target: N = 25 under 3 ms.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import numpy as np


def _time_calls(fun, repeats: int) -> tuple[float, float]:
    """(best, median) wall time of ``fun()`` over ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fun()
        times.append(time.perf_counter() - start)
    return min(times), float(np.median(times))


def _evaluate_next_lattice(evaluate, positions, lattices, eps_ratio, near_field):
    """evaluate() in the next lattice of the iterator ``lattices`` (a shearing cell)."""
    return evaluate(positions, next(lattices), eps_ratio, near_field=near_field)


def run(sizes=(25, 49, 100, 400), repeats: int = 20, eps_ratio: float = 4.0, seed: int = 1) -> list[dict]:
    """Time evaluate() for each N in ``sizes``; returns one dict per (N, near_field)."""
    from ersim.electro import evaluate
    from ersim.electro.ewald import _lattice_sums, ewald_parameters
    from ersim.geometry import monolayer_lattice, random_monolayer

    start = time.perf_counter()
    lattice = monolayer_lattice(4, 0.4)
    evaluate(random_monolayer(4, lattice, seed=seed), lattice, eps_ratio)
    first_call = time.perf_counter() - start
    print(f"first call (numba compile or cache load, two-sphere table): {first_call:.2f} s")
    print(
        f"{'N':>5} {'near field':>10} | fixed cell: {'best ms':>8} {'median ms':>9} | shearing cell: "
        f"{'best ms':>8} {'median ms':>9} | {'alpha':>6} {'k-vectors':>9} {'nf pairs':>8}"
    )
    rows = []
    for n in sizes:
        lattice = monolayer_lattice(n, 0.4, strain=0.3)
        positions = random_monolayer(n, lattice, seed=seed)
        params = ewald_parameters(lattice, n)
        n_k = _lattice_sums(lattice, params).k_vectors.shape[0]
        reps = repeats if n <= 100 else max(3, repeats // 5)
        for near_field in (False, True):
            result = evaluate(positions, lattice, eps_ratio, near_field=near_field)  # warm (tables, caches)
            call = functools.partial(evaluate, positions, lattice, eps_ratio, near_field=near_field)
            best, median = _time_calls(call, reps)
            lattices = iter([monolayer_lattice(n, 0.4, strain=0.3 + 1e-6 * k) for k in range(1, reps + 1)])
            sheared = functools.partial(_evaluate_next_lattice, evaluate, positions, lattices, eps_ratio, near_field)
            best_sheared, median_sheared = _time_calls(sheared, reps)
            rows.append(
                {
                    "n": n,
                    "near_field": near_field,
                    "best_s": best,
                    "median_s": median,
                    "best_sheared_s": best_sheared,
                    "median_sheared_s": median_sheared,
                    "alpha": params.alpha,
                    "n_k": n_k,
                    "near_pairs": result.n_near_pairs,
                }
            )
            print(
                f"{n:5d} {near_field!s:>10} |             {best * 1e3:8.2f} {median * 1e3:9.2f} |"
                f"                {best_sheared * 1e3:8.2f} {median_sheared * 1e3:9.2f} | {params.alpha:6.3f} "
                f"{n_k:9d} {result.n_near_pairs:8d}"
            )
    return rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[25, 49, 100, 400])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs")
    run(tuple(args.sizes), args.repeats)


if __name__ == "__main__":
    main()
