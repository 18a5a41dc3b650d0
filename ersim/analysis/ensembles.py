"""Statistics over runs of one case from different seeds."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.special import stdtrit

from ersim.analysis.rheology import rheology_summary


def ensemble_averages(paths: list[Path], transient: float | None) -> dict[str, dict]:
    """Time averages of one case over runs from different seeds: {name: {"mean", "ci95", "runs", "per_run"}}.

    Each run is averaged over t >= transient (None: min(1, 0.1 T)). One run: its block-averaging 95%
    half-width (ersim.rheology.averages). Several runs: the mean of the run averages with the Student-t
    half-width t_{0.975, n-1} s / sqrt(n) of their scatter, which also covers what a single run's block
    average cannot see (e.g. which strain-periodic state a run settles into). ``per_run`` lists the run
    averages in the order of ``paths``. Names missing from a run are left out.
    """
    per_run = [rheology_summary(path, transient)["values"] for path in paths]
    out = {}
    for name in set.intersection(*(set(values) for values in per_run)):
        means = np.array([values[name]["mean"] for values in per_run])
        if means.size == 1:
            ci = per_run[0][name]["ci95"]
        else:
            ci = float(stdtrit(means.size - 1, 0.975) * means.std(ddof=1) / math.sqrt(means.size))
        out[name] = {
            "mean": float(means.mean()),
            "ci95": ci,
            "runs": int(means.size),
            "per_run": [float(m) for m in means],
        }
    return out
