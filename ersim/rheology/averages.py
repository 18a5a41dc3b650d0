"""Time averages with confidence limits that account for time correlation (block averaging).

Method (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91, 461). A series x_1..x_n of equally spaced samples
is repeatedly coarsened by averaging neighbouring pairs, x'_i = (x_{2i-1} + x_{2i}) / 2 (a trailing odd
sample is dropped), so level k holds n_k ~ n / 2^k blocks of B = 2^k samples. At each level the standard
error of the mean is estimated as if the blocks were independent,

    s_k^2 = sum_i (x_i^(k) - mean)^2 / (n_k (n_k - 1)),

which grows with B while blocks are shorter than the correlation time and then plateaus at the true
standard error, sqrt(2 tau_int / n) sigma. The plateau is located by the criterion of Lee et al. 2011
(Phys. Rev. E 83, 066706): the smallest B with B^3 > 2 n (s_k / s_0)^4, where (s_k / s_0)^2 estimates the
statistical inefficiency 2 tau_int; it balances the bias of too short blocks against the noise of too
few. Levels with fewer than ``min_blocks`` blocks are not used; if no usable level meets the criterion
the largest usable block is taken and ``converged`` is False (the series is too short for its
correlation time and the interval is probably too narrow). The 95% half-width is
t_{0.975, n_k - 1} s_k, the Student-t factor reflecting that s_k comes from n_k blocks.

Default transient (``default_transient``): discard t < min(1, 0.1 T) of a run of duration T. One unit of
strain is the time in which the sheared cell returns onto its initial lattice and the start-up structure has
been sheared by one cell length, and the paper's chains form by t ~ 0.2 (Fig. 4); capping at 10% keeps at
least 90% of a short run. This is a floor, not a guarantee of steady state: the paper (Sec. IV, discussing
Figs. 7-9) reports steady viscosities only after about 3-4 time units at small Ma and about 7 at Ma = inf in
runs of T = 10, so comparisons with its Tables II-IV should pass an explicit, longer ``transient``. The job
service relies on this default (its API reports the window).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import stdtrit

#: Fewest blocks at the level the error is read from (keeps the Student-t factor below 2.4).
DEFAULT_MIN_BLOCKS = 8


@dataclass(frozen=True)
class BlockAverage:
    """Mean of a correlated series with its block-averaging error estimate."""

    mean: float
    ci95: float  #: half-width of the confidence interval (at the requested confidence)
    std_error: float  #: standard error of the mean at the chosen block size
    naive_std_error: float  #: standard error ignoring correlation, s_0
    block_size: int  #: samples per block at the chosen level
    n_blocks: int
    n_samples: int
    converged: bool  #: whether the plateau criterion was met


def blocking_levels(series) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flyvbjerg-Petersen blocking: (block sizes B_k, block counts n_k, standard errors s_k).

    Args:
        series: (n,) equally spaced samples, n >= 2.
    Returns:
        three (K,) arrays for the levels k = 0 .. K-1 that still hold at least two blocks.
    """
    x = np.asarray(series, dtype=np.float64)
    sizes, counts, errors = [], [], []
    block = 1
    while x.size >= 2:
        sizes.append(block)
        counts.append(x.size)
        errors.append(math.sqrt(float(np.var(x)) / (x.size - 1)))
        half = x.size // 2
        x = 0.5 * (x[0 : 2 * half : 2] + x[1 : 2 * half : 2])
        block *= 2
    return np.array(sizes), np.array(counts), np.array(errors)


def block_average(series, confidence: float = 0.95, min_blocks: int = DEFAULT_MIN_BLOCKS) -> BlockAverage:
    """Mean and confidence half-width of a time-correlated series by block averaging (module docstring).

    Args:
        series: (n,) finite, equally spaced samples; n >= 2.
        confidence: two-sided confidence level in (0, 1).
        min_blocks: fewest blocks a level may have to be used (>= 2); short series use what they have.
    Returns:
        BlockAverage. A constant series gives ci95 = 0.
    """
    x = np.asarray(series, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"series must be one-dimensional, got shape {x.shape}")
    if x.size < 2:
        raise ValueError(f"block averaging needs at least 2 samples, got {x.size}")
    if not np.isfinite(x).all():
        raise ValueError("series contains NaN or infinite samples")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    if int(min_blocks) != min_blocks or min_blocks < 2:
        raise ValueError(f"min_blocks must be an integer >= 2, got {min_blocks}")

    sizes, counts, errors = blocking_levels(x)
    usable = np.flatnonzero(counts >= min(min_blocks, x.size))
    s0 = errors[0]
    chosen, converged = int(usable[-1]), False
    for k in usable:
        if s0 == 0.0 or sizes[k] ** 3 > 2.0 * x.size * (errors[k] / s0) ** 4:
            chosen, converged = int(k), True
            break
    n_blocks = int(counts[chosen])
    t_factor = float(stdtrit(n_blocks - 1, 0.5 + 0.5 * confidence))  # Student-t quantile
    return BlockAverage(
        mean=float(x.mean()),
        ci95=t_factor * float(errors[chosen]),
        std_error=float(errors[chosen]),
        naive_std_error=float(s0),
        block_size=int(sizes[chosen]),
        n_blocks=n_blocks,
        n_samples=int(x.size),
        converged=converged,
    )


def default_transient(duration: float) -> float:
    """Start of the averaging window of a run of simulated length ``duration``: min(1, 0.1 duration)."""
    if isinstance(duration, bool) or not (
        isinstance(duration, (int, float, np.floating)) and duration >= 0 and math.isfinite(duration)
    ):
        raise ValueError(f"duration must be a finite number >= 0, got {duration!r}")
    return min(1.0, 0.1 * float(duration))
