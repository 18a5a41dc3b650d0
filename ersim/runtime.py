"""Process-level resources of the numerics: the on-disk table cache and the BLAS thread count."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from threadpoolctl import ThreadpoolController

#: From this matrix size on dense factorisations run with single-threaded BLAS: the matrices are small
#: (11 N <= a few thousand) and threaded BLAS only contends with the other processes on the machine's cores
#: (measured: a 300 x 300 Cholesky 0.9 ms single-threaded, up to 0.4 s with 2 busy threads). Below it the
#: limit is not worth its own cost.
SINGLE_THREAD_FROM = 120

_CONTROLLER: list[ThreadpoolController] = []


def cache_dir() -> Path:
    """Directory for ersim's cached tables: $ERSIM_CACHE_DIR, else ~/.cache/ersim (created)."""
    root = os.environ.get("ERSIM_CACHE_DIR")
    path = Path(root) if root else Path.home() / ".cache" / "ersim"
    path.mkdir(parents=True, exist_ok=True)
    return path


def single_threaded_blas(size: int | None = None) -> contextlib.AbstractContextManager:
    """Context limiting BLAS to one thread (threadpoolctl), for matrices of ``size`` >= SINGLE_THREAD_FROM.

    ``size`` None limits unconditionally (a whole run). The controller is created once, at the first call
    (after NumPy's and SciPy's BLAS are loaded), because creating one scans the loaded libraries.
    """
    if size is not None and size < SINGLE_THREAD_FROM:
        return contextlib.nullcontext()
    if not _CONTROLLER:
        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")
