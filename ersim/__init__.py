"""ersim: Stokesian-dynamics simulation of electrorheological fluids (Bonnecaze & Brady 1992)."""

__version__ = "0.1.0"
