"""Experiment (not part of the model): lubrication saturated below a cut-off gap.

    .venv/bin/python validation/scripts/saturated_lubrication.py XI_SAT OUT.h5

runs the paper's Ma = 1e-3 far-field case (N = 25, seed 1, random start, T = 10.1, output interval 0.01) with
the two-sphere corrections R_2B - R_2B_inf evaluated at max(xi, XI_SAT) instead of xi, the contact floor
unchanged (1e-6 a). It stands for a code that caps the lubrication singularity, one way the paper could
have kept pressed spheres apart; compare with `ersim reproduce convergence --contact-gaps`, which moves
the floor instead. Record: validation/saturated_lubrication_ma1e-3_2026-12-14.txt.
"""

import sys

import numpy as np

import ersim.hydro.pair_resistance as pair_resistance
from ersim.config import SimulationConfig
from ersim.simulation import run_simulation


def main(xi_sat: float, path: str) -> None:
    exact = pair_resistance.correction_scalars
    pair_resistance.correction_scalars = lambda s: exact(np.maximum(np.atleast_1d(np.asarray(s, float)), 2.0 + xi_sat))
    config = SimulationConfig(
        n_particles=25, area_fraction=0.4, mason=1e-3, initial="random", seed=1, duration=10.1, output_interval=0.01
    )
    run_simulation(config, path)


if __name__ == "__main__":
    main(float(sys.argv[1]), sys.argv[2])
