"""Read a job's HDF5 file through ``ersim.io`` for the API, mapping file states to HTTP errors."""

from __future__ import annotations

import importlib
from pathlib import Path

from server.errors import ApiError
from server.settings import RESULTS_SUBDIR
from server.store.models import Job


def results_library(module: str = "ersim.io"):
    """The ``ersim.io`` module, or another reader ``module`` of ersim (503 when it is not installed)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise ApiError(503, f"results library not available: {exc}") from exc


def existing_file(job: Job, data_dir: Path) -> Path:
    """The job's result file in ``<data_dir>/results`` (where workers on every host write, see
    ``ersim worker --results-dir``); 409 when nothing has been written yet."""
    path = (Path(data_dir) / RESULTS_SUBDIR / job.result_path).resolve() if job.result_path else None
    if path is None or not path.is_file():
        raise ApiError(409, f"job {job.id} has no results yet (status {job.status}); poll /jobs/{job.id}")
    return path


def read(job: Job, data_dir: Path, function: str, module: str = "ersim.io", **kwargs):
    """Call ``<module>.<function>(path, **kwargs)`` (default ``ersim.io``) on the job's file.

    A file still being created (or rebuilt by a resuming worker) is answered 503 with Retry-After;
    a request the reader rejects (ValueError, e.g. too few samples) is answered 409 with its message.
    """
    library = results_library(module)
    path = existing_file(job, data_dir)
    try:
        return getattr(library, function)(path, **kwargs)
    except (OSError, KeyError) as exc:
        raise ApiError(
            503, f"results file of job {job.id} is not readable right now ({exc}); retry", headers={"Retry-After": "1"}
        ) from exc
    except ValueError as exc:
        raise ApiError(409, f"job {job.id}: {exc}") from exc
