"""Readers of ersim results files; safe while a :class:`~ersim.io.h5md.RunWriter` is appending.

Each reader opens the file with HDF5 SWMR read access, reads what the writer had flushed, and closes it.
Selections by ``start``/``stop`` are simulated-time intervals [start, stop); ``stride`` then keeps every
stride-th selected sample.
"""

from __future__ import annotations

import json
import math
import numbers
from contextlib import contextmanager
from pathlib import Path

import h5py
import numpy as np

from ersim.io.h5md import (
    OBSERVABLE_NAMES,
    NotAnErsimFileError,
    check_format,
    held_observables,
    load_checkpoint,
    series_groups,
    series_length,
)

_POSITION = "particles/all/position"
_EDGES = "particles/all/box/edges"

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _has_hdf5_signature(path: Path) -> bool:
    """Whether the HDF5 format signature sits at offset 0 or at a user-block offset 512 * 2^k."""
    size = path.stat().st_size
    with open(path, "rb") as handle:
        offset = 0
        while offset + len(_HDF5_SIGNATURE) <= size:
            handle.seek(offset)
            if handle.read(len(_HDF5_SIGNATURE)) == _HDF5_SIGNATURE:
                return True
            offset = 512 if offset == 0 else 2 * offset
    return False


@contextmanager
def open_results(path):
    """Open an ersim results file read-only (SWMR), checking its format.

    Raises FileNotFoundError for a missing file, NotAnErsimFileError for anything that is not an ersim
    results file, and OSError when an HDF5 file cannot be opened now (e.g. a file left "open for write"
    by a non-SWMR writer).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such results file: {path}")
    if not _has_hdf5_signature(path):
        raise NotAnErsimFileError(f"{path} is not an HDF5 file")
    try:
        f = h5py.File(path, "r", swmr=True)
    except OSError:
        f = h5py.File(path, "r")  # files written without SWMR (e.g. by other programs)
    try:
        check_format(f, path)
        yield f
    finally:
        f.close()


def _refreshed_length(group: h5py.Group) -> int:
    """Complete entries of a series, after refreshing its datasets under SWMR.

    Within one process HDF5 shares an open file's metadata between handles, so a handle opened while
    another one is held would see the datasets as they were when the first was opened; SWMR's
    ``refresh`` reloads them.
    """
    return series_length(group, refresh=group.file.swmr_mode)


def _validate_window(start, stop, stride) -> tuple[float, float, int]:
    lo = -math.inf if start is None else start
    hi = math.inf if stop is None else stop
    for name, value in (("start", lo), ("stop", hi)):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or math.isnan(value):
            raise ValueError(f"{name} must be a real number or None, got {value!r}")
    if isinstance(stride, bool) or not isinstance(stride, numbers.Integral) or stride < 1:
        raise ValueError(f"stride must be a positive integer, got {stride!r}")
    return float(lo), float(hi), int(stride)


def _selection(times: np.ndarray, start: float, stop: float, stride: int) -> np.ndarray:
    return np.flatnonzero((times >= start) & (times < stop))[::stride]


def read_config(path) -> dict:
    """The run's SimulationConfig as a dict (parsed from the JSON in /parameters ``ersim_config``)."""
    with open_results(path) as f:
        return json.loads(f["parameters"].attrs["ersim_config"])


def read_observables(path, names=None, start=None, stop=None, stride=1) -> dict:
    """Observable time series: {name: {"step": int64 (K,), "time": (K,), "value": (K,)}}.

    Args:
        names: observable names (default: all of OBSERVABLE_NAMES the file holds: files of older ersim
            versions lack chi_SP and chi_xF); unknown names, or names the file lacks, raise ValueError.
        start, stop: simulated-time window [start, stop) (None: unbounded).
        stride: keep every stride-th sample of the window.
    """
    lo, hi, stride = _validate_window(start, stop, stride)
    every = names is None
    if every:
        names = OBSERVABLE_NAMES
    elif isinstance(names, str):
        names = (names,)
    unknown = sorted(set(names) - set(OBSERVABLE_NAMES))
    if unknown:
        raise ValueError(f"unknown observables {unknown}; known: {list(OBSERVABLE_NAMES)}")
    out = {}
    with open_results(path) as f:
        held = held_observables(f)
        missing = [name for name in names if name not in held]
        if missing and not every:
            raise ValueError(f"{path} holds no series {missing} (written by an older ersim)")
        for name in names:
            if name not in held:
                continue
            group = f[f"observables/{name}"]
            n = _refreshed_length(group)
            time = group["time"][:n]
            idx = _selection(time, lo, hi, stride)
            out[name] = {"step": group["step"][:n][idx], "time": time[idx], "value": group["value"][:n][idx]}
    return out


def read_trajectory(path, start=None, stop=None, stride=1, max_frames=None) -> dict:
    """Stored frames: {"step": (F,), "time": (F,), "box": (F, 3, 3), "positions": (F, N, 3)} [a].

    ``box`` rows are the lattice vectors. After the time window and stride, ``max_frames`` (if given)
    keeps at most that many frames, evenly spaced and including the first and last.
    """
    lo, hi, stride = _validate_window(start, stop, stride)
    if max_frames is not None and (
        isinstance(max_frames, bool) or not isinstance(max_frames, numbers.Integral) or max_frames < 1
    ):
        raise ValueError(f"max_frames must be a positive integer or None, got {max_frames!r}")
    with open_results(path) as f:
        pos, edges = f[_POSITION], f[_EDGES]
        n = min(_refreshed_length(pos), _refreshed_length(edges))
        time = pos["time"][:n]
        idx = _selection(time, lo, hi, stride)
        if max_frames is not None and idx.size > max_frames:
            idx = idx[np.unique(np.linspace(0, idx.size - 1, max_frames).round().astype(np.int64))]
        if idx.size == 0:
            n_particles = pos["value"].shape[1]
            return {
                "step": np.zeros(0, np.int64),
                "time": np.zeros(0),
                "box": np.zeros((0, 3, 3)),
                "positions": np.zeros((0, n_particles, 3)),
            }
        # h5py reads an increasing index list; a plain slice is faster when the selection is regular.
        steps_between = np.diff(idx)
        if steps_between.size == 0 or np.all(steps_between == steps_between[0]):
            sel = slice(int(idx[0]), int(idx[-1]) + 1, int(steps_between[0]) if steps_between.size else 1)
        else:
            sel = idx.tolist()
        return {
            "step": pos["step"][:n][idx],
            "time": time[idx],
            "box": edges["value"][sel],
            "positions": pos["value"][sel],
        }


def read_progress(path) -> dict:
    """How far a run has got: the newest stored step and time, and its last complete checkpoint.

    Returns {"step": int, "time": float, "checkpoint_step": int | None, "checkpoint_time": float | None};
    step and time are those of the newest frame or observable (0 and 0.0 before the first).
    """
    with open_results(path) as f:
        step, time = 0, 0.0
        for group in series_groups(f):
            n = _refreshed_length(group)
            if n and int(group["step"][n - 1]) >= step:
                step, time = int(group["step"][n - 1]), float(group["time"][n - 1])
        checkpoint = load_checkpoint(f)
    return {
        "step": step,
        "time": time,
        "checkpoint_step": None if checkpoint is None else checkpoint[0],
        "checkpoint_time": None if checkpoint is None else checkpoint[1],
    }


__all__ = [
    "NotAnErsimFileError",
    "open_results",
    "read_config",
    "read_observables",
    "read_progress",
    "read_trajectory",
]
