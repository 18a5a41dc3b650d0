"""Request and response bodies of the REST API (the create / public split of each resource)."""

from __future__ import annotations

import datetime as dt
import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ersim.analysis import SUMMARY_NAMES
from ersim.config import SimulationConfig
from ersim.io import OBSERVABLE_NAMES as ALL_OBSERVABLE_NAMES
from ersim.rheology.microstructure import STRUCTURE_NAMES
from server.store.models import Job, JobStatus, Sweep

#: Observables whose mean and 95% confidence half-width /rheology reports.
RHEOLOGY_NAMES = SUMMARY_NAMES
#: Every observable the results files hold.
OBSERVABLE_NAMES = ALL_OBSERVABLE_NAMES
#: Frame averages of the near-contact microstructure that /structure reports.
STRUCTURE_VALUE_NAMES = STRUCTURE_NAMES


class JobCreate(BaseModel):
    """A job request with options; POST /jobs also accepts a bare SimulationConfig."""

    model_config = ConfigDict(extra="forbid")

    config: SimulationConfig
    priority: int = Field(0, ge=-1000, le=1000, description="higher runs first; ties run oldest first")
    name: str | None = Field(None, max_length=200, description="free label")
    max_attempts: int | None = Field(None, ge=1, le=100, description="bound on claims (default: server setting)")


class Progress(BaseModel):
    step: int | None = Field(None, description="integration step of the last checkpoint")
    time: float | None = Field(None, description="simulated time of the last checkpoint")
    fraction: float = Field(description="time / duration, 0 to 1")


class JobPublic(BaseModel):
    id: int
    name: str | None
    status: JobStatus
    priority: int
    attempts: int = Field(description="claims so far (a resumed job has 2 or more)")
    max_attempts: int
    failures: int = Field(description="attempts that ended in an error")
    lost_leases: int = Field(description="attempts whose worker died or stalled")
    cancel_requested: bool
    worker: str | None = Field(description="worker that holds (or last held) the job: host:pid:tag")
    progress: Progress
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    heartbeat_at: dt.datetime | None
    run_seconds: float | None = Field(description="finished_at (or now) minus started_at")
    error: str | None
    config: SimulationConfig
    config_hash: str
    sweep_id: int | None
    links: dict[str, str]


class JobList(BaseModel):
    items: list[JobPublic]
    next_cursor: str | None = Field(description="pass as ?cursor= for the next page; null on the last")


class Estimate(BaseModel):
    mean: float | None = Field(description="time average over the window (null when there are no samples)")
    ci95: float | None = Field(description="95% confidence half-width by block averaging (null when too few)")


class Window(BaseModel):
    start: float | None
    stop: float | None
    n_samples: int


class RheologyOut(BaseModel):
    job_id: int
    status: JobStatus
    provisional: bool = Field(description="true until the job has completed")
    window: Window
    values: dict[str, Estimate]


class StructureWindow(BaseModel):
    start: float = Field(description="frames at t >= start [1/gamma_dot] are averaged")
    n_frames: int


class StructureOut(BaseModel):
    job_id: int
    status: JobStatus
    provisional: bool = Field(description="true until the job has completed")
    window: StructureWindow
    contact_gap: float = Field(description="surface gap [a] below which a pair counts as near contact")
    values: dict[str, float | None] = Field(
        description="frame averages: coordination, fabric_xx/yy/xy, compressional_fraction, log10_gap, clusters, "
        "largest_cluster, spanning and network (fractions of the frames); null where no frame has a "
        "near-contact pair"
    )


class Series(BaseModel):
    step: list[int]
    time: list[float]
    value: list[float | None]


class ObservablesOut(BaseModel):
    job_id: int
    status: JobStatus
    series: dict[str, Series]


class Frame(BaseModel):
    step: int
    time: float
    box: list[list[float]] = Field(description="3 x 3, rows are the lattice vectors [a]")
    positions: list[list[float]] = Field(description="N x 3 sphere centres [a]")


class TrajectoryOut(BaseModel):
    job_id: int
    status: JobStatus
    frames: list[Frame]
    subsampled: bool = Field(
        description="more frames matched than the limit: these are evenly spaced over "
        "the window, first and last included"
    )


class SweepCreate(BaseModel):
    """One job per Mason number (and per near_field choice) on a common base config."""

    model_config = ConfigDict(extra="forbid")

    base: SimulationConfig = Field(description="config shared by every case (its mason is replaced)")
    mason: list[float | Literal["inf"]] = Field(min_length=1, max_length=200, description="Mason numbers")
    near_field: bool | Literal["both"] | None = Field(
        None, description='true, false, "both" (two jobs per Ma), or null for the base config\'s value'
    )
    priority: int = Field(0, ge=-1000, le=1000)
    name: str | None = Field(None, max_length=200)


class FlowPoint(BaseModel):
    job_id: int
    mason: float | Literal["inf"]
    near_field: bool
    status: JobStatus
    eta_T: Estimate | None = Field(description="null until the job's file has samples")


class SweepOut(BaseModel):
    id: int
    name: str | None
    created_at: dt.datetime
    base_config: dict
    jobs: list[JobPublic]
    flow_curve: list[FlowPoint] = Field(description="eta_T +- ci95 against Ma, ordered by Ma then near_field")


class WorkersHealth(BaseModel):
    alive: int
    expected: int


class WorkerPublic(BaseModel):
    """A live worker process (GET /workers)."""

    id: str = Field(description="host:pid:tag")
    host: str = Field(description="host name of the machine it runs on")
    pid: int
    current_job: int | None = Field(description="id of the job it runs; null while idle")
    last_heartbeat: dt.datetime = Field(description="UTC time of its last heartbeat (the database's clock)")
    started_at: dt.datetime
    results_dir: str | None = Field(description="where it writes job files, as that host sees the path")


class WorkerList(BaseModel):
    workers: list[WorkerPublic]
    alive_within_seconds: float = Field(description="a worker is listed while its last heartbeat is this recent")


class Health(BaseModel):
    status: Literal["ok", "degraded"]
    database: Literal["ok"]
    workers: WorkersHealth


class Problem(BaseModel):
    """RFC 9457 problem details (media type application/problem+json)."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    errors: list[dict] | None = None


def finite_or_none(value: float) -> float | None:
    """JSON has no NaN or infinity: map them to null."""
    value = float(value)
    return value if math.isfinite(value) else None


def job_public(job: Job, base_url: str = "") -> JobPublic:
    """The public view of a stored job."""
    end = job.finished_at or (dt.datetime.now(dt.timezone.utc) if job.started_at else None)
    prefix = f"{base_url}/jobs/{job.id}"
    return JobPublic(
        id=job.id,
        name=job.name,
        status=JobStatus(job.status),
        priority=job.priority,
        attempts=job.attempts,
        max_attempts=job.max_attempts,
        failures=job.failures,
        lost_leases=job.lost_leases,
        cancel_requested=job.cancel_requested,
        worker=job.lease_owner,
        progress=Progress(step=job.progress_step, time=job.progress_time, fraction=job.progress_fraction),
        created_at=job.created_at,
        started_at=job.started_at,
        finished_at=job.finished_at,
        heartbeat_at=job.heartbeat_at,
        run_seconds=(end - job.started_at).total_seconds() if job.started_at and end else None,
        error=job.error,
        config=SimulationConfig.model_validate(job.config),
        config_hash=job.config_hash,
        sweep_id=job.sweep_id,
        links={
            "self": prefix,
            "cancel": f"{prefix}/cancel",
            "rheology": f"{prefix}/rheology",
            "observables": f"{prefix}/observables",
            "trajectory": f"{prefix}/trajectory",
            "result": f"{prefix}/result.h5",
        },
    )


def sweep_public(sweep: Sweep, flow_curve: list[FlowPoint]) -> SweepOut:
    return SweepOut(
        id=sweep.id,
        name=sweep.name,
        created_at=sweep.created_at,
        base_config=sweep.base_config,
        jobs=[job_public(job) for job in sweep.jobs],
        flow_curve=flow_curve,
    )
