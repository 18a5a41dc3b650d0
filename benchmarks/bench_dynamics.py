"""Time per step of the coupled model (paper Eq. 5): electrostatics + hydrodynamics + contact floor.

Prints, for N = 25, 49, 100 in the monolayer at phi_A = 0.4, eps_p/eps = 4, Ma = 1e-2, the median wall
time of one velocity evaluation (evaluate + solve) and of one accepted Heun step (two evaluations, the
contact projection, the image search), and the ratios to N = 25 measured in the same run. Compilation and
table builds happen in a warm-up call and are reported apart.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from ersim.config import SimulationConfig
from ersim.dynamics.integrator import IntegratorState
from ersim.dynamics.model import MonolayerModel
from ersim.geometry import random_monolayer
from ersim.simulation import _integrator


def _median_ms(fun, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fun()
        samples.append(time.perf_counter() - start)
    return 1e3 * statistics.median(samples)


def run(sizes=(25, 49, 100), repeats: int = 10, near_field: bool = False) -> list[dict]:
    rows = []
    for n in sizes:
        config = SimulationConfig(n_particles=n, mason=1e-2, near_field=near_field, seed=1)
        model = MonolayerModel(config)
        positions = random_monolayer(n, model.lattice(0.0), seed=1)
        start = time.perf_counter()
        model.velocity(positions, 0.0)
        warmup = time.perf_counter() - start
        velocity_ms = _median_ms(lambda: model.velocity(positions, 0.0), repeats)
        integrator = _integrator(model)
        state = IntegratorState(positions, 0.0, 0.0, 0, 1e-3)

        def one_step():
            nonlocal state
            state = integrator.advance(state, state.time + 1e-3)

        step_ms = _median_ms(one_step, repeats)
        rows.append({"n": n, "warmup_s": warmup, "velocity_ms": velocity_ms, "step_ms": step_ms})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--near-field", action="store_true")
    args = parser.parse_args(argv)
    rows = run(repeats=args.repeats, near_field=args.near_field)
    base = rows[0]
    print(f"{'N':>5} {'velocity ms':>12} {'step ms':>9} {'step / N=25':>12} {'warm-up s':>10}")
    for r in rows:
        print(
            f"{r['n']:>5} {r['velocity_ms']:>12.2f} {r['step_ms']:>9.2f} {r['step_ms'] / base['step_ms']:>12.2f} "
            f"{r['warmup_s']:>10.2f}"
        )
    sizes = np.array([r["n"] for r in rows], dtype=float)
    slope = np.polyfit(np.log(sizes), np.log([r["step_ms"] for r in rows]), 1)[0]
    print(f"scaling of the step time with N: exponent {slope:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
