"""The dielectric contrast of the spheres: the Clausius-Mossotti factor beta."""

from __future__ import annotations

import math


def beta_from_eps_ratio(eps_ratio: float) -> float:
    """Clausius-Mossotti factor beta = (eps_p/eps - 1) / (eps_p/eps + 2) (paper Sect. III; docs/model.md, "System").

    Raises ValueError unless eps_ratio is a finite number > 0; eps_ratio = 1 (beta = 0: the spheres are
    not polarised) is also refused.
    """
    try:
        ratio = float(eps_ratio)
    except (TypeError, ValueError):
        raise ValueError(f"eps_ratio must be a number eps_p/eps > 0, got {eps_ratio!r}") from None
    if not math.isfinite(ratio) or ratio <= 0.0:
        raise ValueError(f"eps_ratio = eps_p/eps must be finite and > 0, got {eps_ratio!r}")
    if ratio == 1.0:
        raise ValueError(
            "eps_ratio = 1: the particles have the permittivity of the fluid (beta = 0), so they are not "
            "polarised and feel no electrostatic force"
        )
    return (ratio - 1.0) / (ratio + 2.0)
