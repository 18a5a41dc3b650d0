"""Frames of results files split by whether a near-contact cluster spans the cell along the field.

    .venv/bin/python validation/scripts/percolation_stress.py RUN.h5 [RUN.h5 ...]

For each file: the frames after the default transient, the fraction in which a cluster of spheres linked
by gaps below 0.1 a winds around the cell along the field (ersim.rheology.microstructure.contact_clusters),
and the mean eta_H and eta_ER over the spanning and the other frames. The paper (Sec. IV C) ties the
hydrodynamic-viscosity excursions to such percolating structures. Record:
validation/clusters_2026-12-14.txt.
"""

import sys

import numpy as np

from ersim.io import read_config, read_observables, read_trajectory
from ersim.rheology.averages import default_transient
from ersim.rheology.microstructure import contact_clusters


def _mean(values: np.ndarray) -> str:
    return f"{values.mean():9.2f}" if values.size else f"{'-':>9s}"


def main(paths: list[str]) -> None:
    print(
        f"{'file':34s} {'frames':>6s} {'spanning':>8s} {'eta_H|span':>10s} {'eta_H|not':>9s} "
        f"{'eta_ER|span':>11s} {'eta_ER|not':>10s}"
    )
    for path in paths:
        start = default_transient(read_config(path)["duration"])
        frames = read_trajectory(path, start=start)
        observables = read_observables(path, names=["eta_H", "eta_ER"], start=start)
        if not np.array_equal(frames["time"], observables["eta_H"]["time"]):
            raise SystemExit(f"{path}: frames and observables are not stored at the same times")
        spanning = np.array(
            [contact_clusters(p, box)["spanning"] == 1.0 for p, box in zip(frames["positions"], frames["box"])]
        )
        eta_h, eta_er = observables["eta_H"]["value"], observables["eta_ER"]["value"]
        print(
            f"{path.rsplit('/', 1)[-1]:34s} {spanning.size:6d} {spanning.mean():8.2f} {_mean(eta_h[spanning]):>10s} "
            f"{_mean(eta_h[~spanning])} {_mean(eta_er[spanning]):>11s} {_mean(eta_er[~spanning]):>10s}"
        )


if __name__ == "__main__":
    main(sys.argv[1:])
