"""Python client of the ersim job server (HTTP through httpx; independent of the server's code).

from ersim.client import ErsimClient
with ErsimClient("http://127.0.0.1:8000") as client:
    job = client.submit({"n_particles": 25, "mason": 1e-2, "duration": 50})
    job = client.wait(job["id"], on_progress=print)
    print(client.rheology(job["id"])["values"]["eta_T"])
    client.download(job["id"], "run.h5")
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypedDict

import httpx

TERMINAL = frozenset({"completed", "failed", "cancelled"})


class JobProgress(TypedDict):
    step: int | None
    time: float | None
    fraction: float


class Job(TypedDict, total=False):
    """A job as the server describes it (GET /jobs/{id})."""

    id: int
    name: str | None
    status: Literal["queued", "running", "completed", "failed", "cancelled"]
    priority: int
    attempts: int
    max_attempts: int
    failures: int
    lost_leases: int
    cancel_requested: bool
    worker: str | None
    progress: JobProgress
    created_at: str
    started_at: str | None
    finished_at: str | None
    run_seconds: float | None
    error: str | None
    config: dict[str, Any]
    config_hash: str
    sweep_id: int | None


class Estimate(TypedDict):
    mean: float | None
    ci95: float | None


class Rheology(TypedDict):
    job_id: int
    status: str
    provisional: bool
    window: dict[str, Any]
    values: dict[str, Estimate]


class Structure(TypedDict):
    job_id: int
    status: str
    provisional: bool
    window: dict[str, Any]
    contact_gap: float
    values: dict[str, float | None]


class ErsimError(Exception):
    """An error answer of the server (problem+json): HTTP status and the server's detail."""

    def __init__(self, status: int, detail: str, body: Any = None):
        super().__init__(f"HTTP {status}: {detail}")
        self.status, self.detail, self.body = status, detail, body


def _config_dict(config: Mapping[str, Any] | Any) -> dict[str, Any]:
    """A plain dict from a mapping or from a pydantic model (e.g. ersim.config.SimulationConfig)."""
    if hasattr(config, "model_dump"):
        return config.model_dump(mode="json")
    return dict(config)


class ErsimClient:
    """Typed wrapper of the REST API; every method raises ErsimError on a 4xx/5xx answer."""

    def __init__(
        self,
        base_url: str = "http://127.0.0.1:8000",
        *,
        api_key: str | None = None,
        timeout: float = 30.0,
        transport: httpx.BaseTransport | None = None,
    ):
        headers = {"X-API-Key": api_key} if api_key else {}
        self._http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout, transport=transport)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> ErsimClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _request(self, method: str, path: str, **kwargs) -> httpx.Response:
        response = self._http.request(method, path, **kwargs)
        if response.is_error:
            try:
                body = response.json()
                detail = body.get("detail", response.text) if isinstance(body, dict) else response.text
            except ValueError:
                body, detail = None, response.text or response.reason_phrase
            raise ErsimError(response.status_code, str(detail), body)
        return response

    def _json(self, method: str, path: str, **kwargs) -> Any:
        return self._request(method, path, **kwargs).json()

    # -- jobs ------------------------------------------------------------------------------------
    def submit(
        self,
        config: Mapping[str, Any] | Any,
        *,
        priority: int = 0,
        name: str | None = None,
        idempotency_key: str | None = None,
    ) -> Job:
        """POST /jobs: queue one simulation; the same ``idempotency_key`` returns the existing job."""
        body: dict[str, Any] = {"config": _config_dict(config), "priority": priority}
        if name is not None:
            body["name"] = name
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        return self._json("POST", "/jobs", json=body, headers=headers)

    def job(self, job_id: int) -> Job:
        """GET /jobs/{id}: status, progress, attempts, timings, error."""
        return self._json("GET", f"/jobs/{int(job_id)}")

    def list_jobs(
        self, status: Sequence[str] | str | None = None, *, limit: int = 50, cursor: str | None = None
    ) -> dict[str, Any]:
        """GET /jobs: one page ``{"items": [...], "next_cursor": ...}``, newest first."""
        params: list[tuple[str, Any]] = [("limit", limit)]
        statuses = [status] if isinstance(status, str) else list(status or [])
        params += [("status", s) for s in statuses]
        if cursor:
            params.append(("cursor", cursor))
        return self._json("GET", "/jobs", params=params)

    def iter_jobs(self, status: Sequence[str] | str | None = None, *, page_size: int = 100) -> Iterator[Job]:
        """Every job (optionally of some statuses), following the pagination cursor."""
        cursor = None
        while True:
            page = self.list_jobs(status, limit=page_size, cursor=cursor)
            yield from page["items"]
            cursor = page["next_cursor"]
            if cursor is None:
                return

    def cancel(self, job_id: int) -> Job:
        """POST /jobs/{id}/cancel: a queued job stops now, a running one at its next checkpoint."""
        return self._json("POST", f"/jobs/{int(job_id)}/cancel")

    def wait(
        self,
        job_id: int,
        *,
        poll_interval: float = 1.0,
        timeout: float | None = None,
        on_progress: Callable[[Job], None] | None = None,
    ) -> Job:
        """Poll until the job is completed, failed or cancelled; returns it (TimeoutError after ``timeout`` s)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            job = self.job(job_id)
            if on_progress is not None:
                on_progress(job)
            if job["status"] in TERMINAL:
                return job
            if deadline is not None and time.monotonic() >= deadline:
                raise TimeoutError(f"job {job_id} still {job['status']} after {timeout} s")
            time.sleep(poll_interval)

    # -- results ---------------------------------------------------------------------------------
    def rheology(self, job_id: int, *, transient: float | None = None) -> Rheology:
        """GET /jobs/{id}/rheology: mean and 95% CI of each viscosity, normal stress difference, energy."""
        params = {} if transient is None else {"transient": transient}
        return self._json("GET", f"/jobs/{int(job_id)}/rheology", params=params)

    def structure(
        self, job_id: int, *, transient: float | None = None, contact_gap: float | None = None, stride: int = 1
    ) -> Structure:
        """GET /jobs/{id}/structure: frame averages of the near-contact microstructure (coordination, fabric,
        gaps, clusters; ``spanning`` and ``network`` as fractions of the frames) for gaps below
        ``contact_gap`` [a] (server default 0.1)."""
        params: dict[str, Any] = {"stride": stride}
        if transient is not None:
            params["transient"] = transient
        if contact_gap is not None:
            params["contact_gap"] = contact_gap
        return self._json("GET", f"/jobs/{int(job_id)}/structure", params=params)

    def observables(
        self,
        job_id: int,
        names: Sequence[str] | None = None,
        *,
        start: float | None = None,
        stop: float | None = None,
        stride: int = 1,
    ) -> dict[str, dict[str, list]]:
        """GET /jobs/{id}/observables: ``{name: {"step", "time", "value"}}`` for times in [start, stop)."""
        params: dict[str, Any] = {"stride": stride}
        if names:
            params["names"] = ",".join(names)
        if start is not None:
            params["start"] = start
        if stop is not None:
            params["stop"] = stop
        return self._json("GET", f"/jobs/{int(job_id)}/observables", params=params)["series"]

    def trajectory(
        self,
        job_id: int,
        *,
        start: float | None = None,
        stop: float | None = None,
        stride: int = 1,
        max_frames: int = 100,
    ) -> dict[str, Any]:
        """GET /jobs/{id}/trajectory: ``{"frames": [{"step", "time", "box", "positions"}], "subsampled"}``."""
        params: dict[str, Any] = {"stride": stride, "max_frames": max_frames}
        if start is not None:
            params["start"] = start
        if stop is not None:
            params["stop"] = stop
        return self._json("GET", f"/jobs/{int(job_id)}/trajectory", params=params)

    def download(self, job_id: int, path: str | Path) -> Path:
        """GET /jobs/{id}/result.h5 into ``path`` (written to a temporary name, then renamed)."""
        path = Path(path)
        partial = path.with_name(path.name + ".part")
        with self._http.stream("GET", f"/jobs/{int(job_id)}/result.h5") as response:
            if response.is_error:
                response.read()
                try:
                    detail = response.json().get("detail", response.text)
                except ValueError:
                    detail = response.text
                raise ErsimError(response.status_code, str(detail))
            with open(partial, "wb") as handle:
                for chunk in response.iter_bytes():
                    handle.write(chunk)
        partial.replace(path)
        return path

    # -- sweeps and health -----------------------------------------------------------------------
    def create_sweep(
        self,
        base: Mapping[str, Any] | Any,
        mason: Sequence[float | str],
        *,
        near_field: bool | Literal["both"] | None = None,
        priority: int = 0,
        name: str | None = None,
    ) -> dict[str, Any]:
        """POST /sweeps: one job per Mason number (two with ``near_field="both"``)."""
        body: dict[str, Any] = {"base": _config_dict(base), "mason": list(mason), "priority": priority}
        if near_field is not None:
            body["near_field"] = near_field
        if name is not None:
            body["name"] = name
        return self._json("POST", "/sweeps", json=body)

    def sweep(self, sweep_id: int) -> dict[str, Any]:
        """GET /sweeps/{id}: the jobs and the flow curve eta_T(Ma) so far."""
        return self._json("GET", f"/sweeps/{int(sweep_id)}")

    def health(self) -> dict[str, Any]:
        """GET /healthz."""
        return self._json("GET", "/healthz")


__all__ = ["TERMINAL", "ErsimClient", "ErsimError", "Estimate", "Job", "JobProgress", "Rheology", "Structure"]
