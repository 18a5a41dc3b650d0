"""A job's HDF5 file for the API: where it is, and the one mapping of its file states to HTTP errors."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from server.errors import ApiError
from server.settings import RESULTS_SUBDIR
from server.store.models import Job


def existing_file(job: Job, data_dir: Path) -> Path:
    """The job's result file in ``<data_dir>/results`` (where workers on every host write, see
    ``ersim worker --results-dir``); 409 when nothing has been written yet."""
    path = (Path(data_dir) / RESULTS_SUBDIR / job.result_path).resolve() if job.result_path else None
    if path is None or not path.is_file():
        raise ApiError(409, f"job {job.id} has no results yet (status {job.status}); poll /jobs/{job.id}")
    return path


@contextmanager
def reading(job: Job, data_dir: Path) -> Iterator[Path]:
    """The job's results file (:func:`existing_file`) for the readers called in the block, whose errors
    become HTTP errors here:

    * no file yet: 409 (from :func:`existing_file`);
    * a file still being created, or rebuilt by a resuming worker (OSError, KeyError): 503 with Retry-After;
    * a request the data cannot answer (ValueError, e.g. too few samples or no frames yet): 409 with its
      message.

    Usage: ``with reading(job, data_dir) as path: summary = rheology_summary(path)``.
    """
    path = existing_file(job, data_dir)
    try:
        yield path
    except (OSError, KeyError) as exc:
        raise ApiError(
            503, f"results file of job {job.id} is not readable right now ({exc}); retry", headers={"Retry-After": "1"}
        ) from exc
    except ValueError as exc:
        raise ApiError(409, f"job {job.id}: {exc}") from exc
