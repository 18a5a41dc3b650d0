"""Dense against fast (particle-mesh Ewald + conjugate gradients) ersim.electro.evaluate, side by side.

Run: ``python -m benchmarks.bench_electro_mesh [--sizes 100 400 1000 4000 10000] [--dense-max 1000]
[--tolerance 1e-4] [--repeats 3] [--crossover 100 200 300 400 600]``. Monolayer at area fraction 0.4 in a
square cell at strain 0.3, eps_p/eps = 4, field along y, near field on; spheres on a square grid jittered by
up to 0.3 a (random sequential addition is O(N^2) per sphere), seeded. Each (method, N) runs in its own
process: best wall time per evaluate() of ``repeats`` calls after one warm-up call, CG iterations, peak
resident memory above that of the process after the warm-up on a 4-sphere cell (ru_maxrss, so numba's
arrays count too), and the largest relative difference of the fast forces from the dense ones. The
crossover is the smallest N of ``--crossover`` from which fast is faster.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np


def jittered_monolayer(n: int, strain: float = 0.3, seed: int = 1):
    """(positions (n, 3), lattice): a square grid of spacing (pi / 0.4)^(1/2) = 2.80 a, jittered by up to 0.3 a."""
    from ersim.geometry import monolayer_lattice

    lattice = monolayer_lattice(n, 0.4, strain=strain)
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side), indexing="ij"), axis=-1).reshape(-1, 2)[:n]
    rng = np.random.default_rng(seed)
    frac = (grid + 0.5) / side
    positions = np.c_[frac @ lattice[:2, :2], np.zeros(n)]
    positions[:, :2] += rng.uniform(-0.3, 0.3, size=(n, 2))
    return positions, lattice


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure(method: str, n: int, tolerance: float, repeats: int) -> dict:
    """Time, iterations and peak memory of one method at one N (in this process)."""
    from ersim.electro import evaluate

    small, small_lattice = jittered_monolayer(4)
    evaluate(small, small_lattice, 4.0, method=method)  # compile or load numba caches, two-sphere table
    base = _peak_rss_mb()
    positions, lattice = jittered_monolayer(n)
    result = evaluate(positions, lattice, 4.0, method=method, tolerance=tolerance)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        evaluate(positions, lattice, 4.0, method=method, tolerance=tolerance)
        times.append(time.perf_counter() - start)
    row = {
        "method": method,
        "n": n,
        "best_s": min(times),
        "iterations": result.iterations,
        "peak_mb": _peak_rss_mb() - base,
        "forces": result.forces.tolist(),
    }
    if result.mesh_params is not None:
        row["mesh"] = {
            "alpha": result.mesh_params.alpha,
            "r_cut": result.mesh_params.r_cut,
            "grid": list(result.mesh_params.grid),
            "order": result.mesh_params.order,
        }
    return row


def _run_child(method: str, n: int, tolerance: float, repeats: int) -> dict:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmarks.bench_electro_mesh",
            "--child",
            method,
            str(n),
            str(tolerance),
            str(repeats),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 400, 1000, 4000, 10000])
    parser.add_argument("--dense-max", type=int, default=1000, help="largest N run with the dense method")
    parser.add_argument("--tolerance", type=float, default=1e-4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--crossover", type=int, nargs="*", default=[100, 200, 300, 400, 600])
    parser.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        method, n, tolerance, repeats = args.child
        print(json.dumps(measure(method, int(n), float(tolerance), int(repeats))))
        return
    print(f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}, {os.cpu_count()} CPUs")
    print(
        f"{'N':>6} | {'dense s':>8} {'dense MB':>8} | {'fast s':>8} {'fast MB':>8} {'CG it':>5} | "
        f"{'alpha':>6} {'r_cut':>6} {'grid':>14} {'P':>2} | {'speed-up':>8} {'|dF|/|F|':>9}"
    )
    for n in args.sizes:
        fast = _run_child("fast", n, args.tolerance, args.repeats if n <= 4000 else 1)
        dense = _run_child("dense", n, args.tolerance, args.repeats) if n <= args.dense_max else None
        mesh = fast["mesh"]
        grid = "x".join(map(str, mesh["grid"]))
        dense_cols = f"{'-':>8} {'-':>8}"
        tail = f"{'-':>8} {'-':>9}"
        if dense is not None:
            dense_cols = f"{dense['best_s']:8.3f} {dense['peak_mb']:8.0f}"
            diff = np.linalg.norm(np.subtract(fast["forces"], dense["forces"])) / np.linalg.norm(dense["forces"])
            tail = f"{dense['best_s'] / fast['best_s']:8.2f} {diff:9.1e}"
        print(
            f"{n:6d} | {dense_cols} | {fast['best_s']:8.3f} {fast['peak_mb']:8.0f} {fast['iterations']:5d} | "
            f"{mesh['alpha']:6.3f} {mesh['r_cut']:6.2f} {grid:>14} {mesh['order']:2d} | {tail}",
            flush=True,
        )
    if args.crossover:
        crossover = None
        print("crossover scan (best s): N dense fast")
        for n in args.crossover:
            dense = _run_child("dense", n, args.tolerance, args.repeats)["best_s"]
            fast = _run_child("fast", n, args.tolerance, args.repeats)["best_s"]
            print(f"  {n:5d} {dense:8.4f} {fast:8.4f}", flush=True)
            if crossover is None and fast < dense:
                crossover = n
        print(f"measured crossover: fast is faster from N = {crossover} (of {args.crossover})")


if __name__ == "__main__":
    main()
