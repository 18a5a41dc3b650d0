"""A job's HDF5 file for the API: where it is, and the one mapping of its file states to HTTP errors."""

from __future__ import annotations

import asyncio
import functools
import json
import logging
import re
import threading
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path

from ersim.io.readers import NotAnErsimFileError, check_complete, writer_gone
from server.errors import ApiError
from server.settings import RESULTS_SUBDIR
from server.store.models import TERMINAL_STATUSES, Job, JobStatus

log = logging.getLogger("ersim.server")

#: Statuses whose file no worker writes any more (HDF5 may then check it fully, see ersim.io.writer_gone).
ENDED = frozenset(status.value for status in TERMINAL_STATUSES)

#: An absolute filesystem path inside a message (an HDF5 error names its file).
_ABSOLUTE_PATH = re.compile(r"(?<![\w.])/[^\s'\",()]+")


def public_message(exc: BaseException, path: Path) -> str:
    """``exc``'s message without server filesystem paths."""
    return _ABSOLUTE_PATH.sub("<file>", str(exc).replace(str(path), "the results file"))


def _has_written(job: Job) -> bool:
    """A worker has published a checkpoint (after fsyncing it) or the job completed: its file must exist."""
    return job.status == JobStatus.completed.value or job.progress_step is not None


def existing_file(job: Job, data_dir: Path) -> Path:
    """The job's result file in ``<data_dir>/results`` (where workers on every host write, see
    ``ersim worker --results-dir``): 409 while nothing has been written, 410 when the file of a job that
    had written one is gone."""
    path = (Path(data_dir) / RESULTS_SUBDIR / job.result_path).resolve() if job.result_path else None
    if path is not None and path.is_file():
        return path
    if _has_written(job):
        raise ApiError(
            410,
            f"the results of job {job.id} (status {job.status}) are gone: its file was removed from the results "
            "storage; submit the run again",
        )
    if job.status in ENDED:
        raise ApiError(409, f"job {job.id} has no results (status {job.status}): it ended before writing any")
    raise ApiError(409, f"job {job.id} has no results yet (status {job.status}); poll /jobs/{job.id}")


def damaged(job: Job, reason: str) -> ApiError:
    return ApiError(
        410,
        f"the results file of job {job.id} is damaged ({reason}); its results cannot be read: submit the run again",
    )


@contextmanager
def reading(job: Job, data_dir: Path) -> Iterator[Path]:
    """The job's results file (:func:`existing_file`) for the readers called in the block, whose errors
    become HTTP errors here:

    * no file yet: 409; the file of a job that had written one is gone: 410 (from :func:`existing_file`);
    * a damaged file of a job whose run has ended: 410 naming the job, found before any read where possible
      (a file shorter than its superblock's end of file, a corrupt superblock: ersim.io.check_complete) and
      otherwise by HDF5 itself, which opens such files without SWMR (ersim.io.writer_gone) and so fails at
      once where a SWMR reader would retry for ever;
    * a file still being created, or rebuilt by a resuming worker (any other read error while the job is
      queued or running): 503 with Retry-After;
    * a request the data cannot answer (ValueError, e.g. too few samples or no frames yet): 409 with its
      message.

    No message names a server path. Usage: ``with reading(job, data_dir) as path: summary = rheology_summary(path)``.
    """
    path = existing_file(job, data_dir)
    ended = job.status in ENDED
    try:
        if ended:
            check_complete(path)
        with writer_gone() if ended else nullcontext():
            yield path
    except ApiError:
        raise
    except (NotAnErsimFileError, json.JSONDecodeError) as exc:
        raise damaged(job, public_message(exc, path)) from exc
    except ValueError as exc:
        raise ApiError(409, f"job {job.id}: {public_message(exc, path)}") from exc
    except Exception as exc:  # whatever HDF5 raises on a file it cannot read
        if ended:
            log.warning("results file of job %s is damaged: %s", job.id, exc)
            raise damaged(job, public_message(exc, path)) from exc
        raise ApiError(
            503,
            f"the results file of job {job.id} is not readable right now ({public_message(exc, path)}); retry",
            headers={"Retry-After": "1"},
        ) from exc


def time_bounded(route):
    """Make the sync results route ``route`` run in a daemon thread of its own and answer 503 when it takes
    longer than ``ERSIM_RESULTS_READ_SECONDS``: a read that hangs inside HDF5 holds neither its request nor,
    at shutdown, the server process (a daemon thread does not keep it alive)."""

    @functools.wraps(route)
    async def bounded(*args, **kwargs):
        loop = asyncio.get_running_loop()
        answer = loop.create_future()

        def settle(result=None, error=None) -> None:
            if not answer.done():
                answer.set_exception(error) if error is not None else answer.set_result(result)

        def run() -> None:
            try:
                result = route(*args, **kwargs)
            except BaseException as exc:  # handed to the request
                loop.call_soon_threadsafe(settle, None, exc)
            else:
                loop.call_soon_threadsafe(settle, result)

        threading.Thread(target=run, name=f"results-{route.__name__}", daemon=True).start()
        limit = kwargs["settings"].results_read_seconds
        try:
            return await asyncio.wait_for(asyncio.shield(answer), limit)
        except TimeoutError:
            what = next((f"{name[:-3]} {kwargs[name]}" for name in ("job_id", "sweep_id") if name in kwargs), "a job")
            log.error("reading the results of %s took longer than %g s", what, limit)
            raise ApiError(
                503,
                f"reading the results of {what} took longer than {limit:g} s (ERSIM_RESULTS_READ_SECONDS); "
                "its file may be damaged",
            ) from None

    return bounded
