"""Benchmark of the two-sphere resistance table (ersim.hydro.resistance_scalars): build, load and evaluation.

Run: ``python -m benchmarks.bench_resistance_table [--points 10000] [--repeats 5]``. It reports the time to
build the table from scratch in an empty cache directory (recurrences, near-contact constants and the
spline table; numba compilation done beforehand, as on a CI machine with a compiled cache but no table),
the time to load the cached ``.npz`` file into a table, and the best time to evaluate all 22 scalars at
``--points`` separations s = 2 + 10^U(-7, 1.5). Budgets: build under 30 s (a cold CI run), load under
50 ms and 10 000 separations under 10 ms (measured about 6 s, 3 ms and 2 ms on an idle core).
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def _best(func, repeats: int) -> float:
    """Best wall time [s] of ``repeats`` calls of ``func()``."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def run(points: int = 10_000, repeats: int = 5, seed: int = 1) -> dict:
    """Times [s] of the table build, the table load and one evaluation at ``points`` separations."""
    import numpy as np

    from ersim.hydro import resistance_functions as rf
    from ersim.hydro import resistance_scalars

    resistance_scalars(2.7)  # numba compilation (or its cache) and the current table
    caches = (rf._series_u_coefficients, rf._remainder_coefficients, rf._near_contact_constants, rf._table)
    previous = os.environ.get("ERSIM_CACHE_DIR")
    with tempfile.TemporaryDirectory(prefix="ersim-bench-table-") as empty:
        os.environ["ERSIM_CACHE_DIR"] = empty
        for cached in caches:
            cached.cache_clear()
        try:
            start = time.perf_counter()
            resistance_scalars(2.7)
            build = time.perf_counter() - start
            path = rf.table_path()

            def load():
                with np.load(path) as data:
                    return rf._Table({key: data[key] for key in data.files})

            load_time = _best(load, repeats)
            s = 2.0 + 10.0 ** np.random.default_rng(seed).uniform(-7.0, 1.5, points)
            evaluate = _best(lambda: resistance_scalars(s), repeats)
        finally:
            if previous is None:
                os.environ.pop("ERSIM_CACHE_DIR", None)
            else:
                os.environ["ERSIM_CACHE_DIR"] = previous
            rf._table.cache_clear()
    return {"build_s": build, "load_s": load_time, "evaluate_s": evaluate, "points": points}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    r = run(args.points, args.repeats)
    print(f"table built from scratch: {r['build_s']:.2f} s (budget 30 s)")
    print(f"table loaded from its .npz file: {1e3 * r['load_s']:.2f} ms (best of {args.repeats}; budget 50 ms)")
    print(
        f"22 scalars at {r['points']} separations: {1e3 * r['evaluate_s']:.2f} ms "
        f"(best of {args.repeats}; budget 10 ms for 10 000)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
