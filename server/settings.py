"""Typed settings of the server and its workers, read from ``ERSIM_*`` environment variables."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

#: Import path of the simulation runner a worker calls (the runner contract of worker.loop).
DEFAULT_RUNNER = "ersim.simulation:run_simulation"

#: The results directory inside the data directory (what the server serves from).
RESULTS_SUBDIR = "results"

#: Bind addresses that listen on every interface (the Host allow-list then defaults to any host).
WILDCARD_ADDRESSES = frozenset({"0.0.0.0", "::", ""})
#: Names of this machine a local client may use in the Host header.
LOOPBACK_NAMES = frozenset({"localhost", "127.0.0.1", "::1"})


class Settings(BaseSettings):
    """Server and worker settings; every field can be set as ``ERSIM_<FIELD>`` (e.g. ``ERSIM_DATA_DIR``)."""

    model_config = SettingsConfigDict(env_prefix="ERSIM_", extra="ignore")

    data_dir: Path = Field(Path("ersim-data"), description="holds the SQLite database and results/*.h5")
    database_url: str | None = Field(
        None,
        description="SQLAlchemy URL (sqlite:///path or postgresql+psycopg://user@host/db); "
        "default sqlite:///<data_dir>/ersim.db",
    )
    results_dir: Path | None = Field(
        None,
        description="where a worker writes job files: storage shared with the server, which serves "
        "<data_dir>/results (default: <data_dir>/results)",
    )
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    workers: int = Field(2, ge=0, le=64, description="worker processes started by `ersim serve`")
    api_key: str | None = Field(None, description="when set, requests need a matching X-API-Key header")
    runner: str = Field(DEFAULT_RUNNER, description="module:function of the simulation runner")
    lease_seconds: float = Field(60.0, gt=0.0, description="a claimed job's lease; renewed by heartbeats")
    heartbeat_seconds: float = Field(10.0, gt=0.0, description="interval of lease-renewing heartbeats")
    poll_seconds: float = Field(1.0, gt=0.0, description="idle worker's wait between claim attempts")
    listen: bool = Field(
        True,
        description="PostgreSQL: idle workers wait on LISTEN/NOTIFY (claim attempts "
        "then only every lease_seconds / 2) instead of polling",
    )
    max_jobs: int | None = Field(None, ge=1, description="a worker exits after running this many jobs")
    idle_timeout: float | None = Field(None, ge=0.0, description="a worker exits after this long without a job")
    max_attempts: int = Field(3, ge=1, le=100, description="default bound on claims of one job")
    max_page_size: int = Field(200, ge=1)
    max_trajectory_frames: int = Field(1000, ge=1, description="cap on frames per trajectory request")
    max_trajectory_values: int = Field(3_000_000, ge=1, description="cap on coordinates per trajectory request")
    max_series_points: int = Field(1_000_000, ge=1, description="cap on points per observables request")
    max_frames: int = Field(
        1_000_000, ge=1, description="cap on the frames a job stores (duration / output_interval + 1), at submission"
    )
    max_job_seconds: float = Field(
        7 * 86400.0,
        gt=0.0,
        description="wall-clock limit of a job, from its first start; a worker checks it at every checkpoint "
        "and ends a job past it as failed",
    )
    results_read_seconds: float = Field(
        30.0, gt=0.0, description="time limit of one results request (a read that hangs in HDF5 answers 503)"
    )
    max_body_bytes: int = Field(1 << 20, ge=1, description="largest request body; larger ones get 413 unread")
    allowed_hosts: str | None = Field(
        None,
        description="comma-separated host names the Host header may carry, or * for any (DNS-rebinding guard); "
        "default: the bind address and localhost (any when bound to 0.0.0.0 or ::)",
    )

    @model_validator(mode="after")
    def _heartbeat_within_lease(self) -> Settings:
        if self.heartbeat_seconds >= self.lease_seconds:
            raise ValueError(
                f"heartbeat_seconds ({self.heartbeat_seconds}) must be shorter than lease_seconds ({self.lease_seconds})"
            )
        return self

    @property
    def resolved_allowed_hosts(self) -> frozenset[str] | None:
        """Host names (lower case, no port) a request may address; None: any."""
        if self.allowed_hosts is not None:
            names = {name.strip().lower().strip("[]") for name in self.allowed_hosts.split(",") if name.strip()}
            return None if "*" in names else frozenset(names)
        if self.host in WILDCARD_ADDRESSES:
            return None
        return frozenset({self.host.lower().strip("[]"), *LOOPBACK_NAMES})

    @property
    def resolved_database_url(self) -> str:
        """The database URL, defaulting to a SQLite file in the data directory."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'ersim.db').resolve()}"

    @property
    def served_results_dir(self) -> Path:
        """The results directory of the data directory: the server reads job files here."""
        return self.data_dir / RESULTS_SUBDIR

    @property
    def resolved_results_dir(self) -> Path:
        """Where workers write job files: ``results_dir``, else the data directory's."""
        return self.results_dir if self.results_dir is not None else self.served_results_dir

    def prepare_data_dir(self) -> None:
        """Create the results directory (and the data directory when it holds the SQLite database)."""
        self.resolved_results_dir.mkdir(parents=True, exist_ok=True)
        if not self.database_url:
            self.data_dir.mkdir(parents=True, exist_ok=True)
