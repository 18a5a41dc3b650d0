"""Near-contact microstructure of a results file, averaged over its frames (ersim.rheology.microstructure)."""

from __future__ import annotations

import math

import numpy as np

from ersim.io import read_config, read_trajectory
from ersim.observables import STRUCTURE_NAMES
from ersim.rheology.averages import default_transient
from ersim.rheology.microstructure import CONTACT_GAP, check_contact_gap, frame_structure


def structure_averages(path, transient: float | None = None, stride: int = 1, contact_gap: float = CONTACT_GAP) -> dict:
    """Frame averages of ``frame_structure`` (fabric and clusters) over the frames at t >= transient.

    ``transient`` None: ``default_transient`` of the run's duration (as the rheology averages);
    ``stride`` takes every stride-th frame. Returns {"frames": F, "transient": start used, "contact_gap": ...,
    name: mean} with the fabric means over frames that have near-contact pairs (``coordination`` and the
    cluster quantities over all frames).
    """
    check_contact_gap(contact_gap)
    if transient is None:
        transient = default_transient(read_config(path)["duration"])
    frames = read_trajectory(path, start=transient, stride=stride)
    rows = [frame_structure(positions, box, contact_gap) for positions, box in zip(frames["positions"], frames["box"])]
    out: dict = {"frames": len(rows), "transient": float(transient), "contact_gap": contact_gap}
    for name in STRUCTURE_NAMES:
        values = np.array([row[name] for row in rows], dtype=np.float64)
        finite = values[np.isfinite(values)]
        out[name] = float(finite.mean()) if finite.size else math.nan
    return out
