"""Benchmark of the job queue's own overhead: tiny jobs drained by W worker processes, SQLite and PostgreSQL.

Run: ``python -m benchmarks.bench_queue [--jobs 400] [--workers 8] [--runner toy|noop] [--backends sqlite
postgresql] [--postgres-url postgresql://postgres@127.0.0.1:5432/postgres]``. For each backend it makes a
fresh database (a temporary SQLite file; a new PostgreSQL database, dropped afterwards), queues ``--jobs``
tiny jobs, starts ``--workers`` processes running the real worker loop (``worker.loop.Worker``, lease
heartbeat thread and file lock included) in burst mode, releases them together, and reports jobs per
minute claimed and completed (first release to last claim / last completion) and the latency of each
successful claim (one claim transaction, timed in the worker). ``--runner toy`` runs the service tests'
toy model for 2 outputs (an HDF5 file created, one fsynced checkpoint); ``noop`` reports one checkpoint
and writes nothing, leaving the queue alone.
"""

from __future__ import annotations

import argparse
import multiprocessing
import secrets
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

TINY = {"n_particles": 3, "duration": 0.2, "output_interval": 0.1}


@dataclass
class NoopProgress:
    step: int
    time: float
    fraction: float
    finished: bool


def noop_runner(config, path, *, resume=True, on_checkpoint=None):
    """Report one final checkpoint and write nothing (the runner contract with no work)."""
    progress = NoopProgress(1, config.duration, 1.0, True)
    if on_checkpoint is not None:
        on_checkpoint(progress)
    return progress


def _worker_process(url: str, results_dir: str, runner_name: str, start_line, out_queue) -> None:
    from server.store import JobStore, make_engine
    from worker.loop import Worker

    if runner_name == "toy":
        from tests.support.toy_runner import run_toy as runner
    else:
        runner = noop_runner
    store = JobStore(make_engine(url))
    store.ping()
    claims: list[tuple[float, float]] = []  # (end time, latency) of each successful claim
    completions: list[float] = []
    claim, complete = store.claim, store.complete

    def timed_claim(worker_id, lease_seconds):
        started = time.perf_counter()
        job = claim(worker_id, lease_seconds)
        if job is not None:
            claims.append((time.perf_counter(), time.perf_counter() - started))
        return job

    def timed_complete(job_id, token):
        done = complete(job_id, token)
        completions.append(time.perf_counter())
        return done

    store.claim, store.complete = timed_claim, timed_complete
    worker = Worker(
        store, Path(results_dir), runner=runner, lease_seconds=60.0, heartbeat_seconds=10.0, poll_seconds=0.05
    )
    start_line.wait()
    worker.run_forever(burst=True)
    empty = []
    for _ in range(20):  # claims on the drained queue
        started = time.perf_counter()
        claim(worker.id, 60.0)
        empty.append(time.perf_counter() - started)
    out_queue.put({"claims": claims, "completions": completions, "empty": empty})
    store.engine.dispose()


def _database(backend: str, postgres_url: str, tmp: Path):
    """(SQLAlchemy URL, cleanup function) of a fresh database of ``backend``."""
    if backend == "sqlite":
        return f"sqlite:///{tmp / 'bench.db'}", lambda: None
    import psycopg

    name = f"ersim_bench_{secrets.token_hex(4)}"
    with psycopg.connect(postgres_url, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')

    def drop():
        with psycopg.connect(postgres_url, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    url = postgres_url.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://", 1) + f"/{name}"
    return url, drop


def run(
    backend: str,
    jobs: int = 400,
    workers: int = 8,
    runner: str = "toy",
    postgres_url: str = "postgresql://postgres@127.0.0.1:5432/postgres",
) -> dict:
    """Drain ``jobs`` tiny jobs with ``workers`` processes on ``backend``; returns the measured figures."""
    from ersim.config import SimulationConfig
    from server.store import JobStore, make_engine
    from server.store.migrate import upgrade

    with tempfile.TemporaryDirectory(prefix="ersim-bench-queue-") as tmp_name:
        tmp = Path(tmp_name)
        url, cleanup = _database(backend, postgres_url, tmp)
        try:
            upgrade(url)
            store = JobStore(make_engine(url))
            for seed in range(jobs):
                store.submit(SimulationConfig(**TINY, seed=seed))
            ctx = multiprocessing.get_context("spawn")
            start_line, out_queue = ctx.Barrier(workers + 1), ctx.Queue()
            procs = [
                ctx.Process(target=_worker_process, args=(url, str(tmp / "results"), runner, start_line, out_queue))
                for _ in range(workers)
            ]
            for proc in procs:
                proc.start()
            start_line.wait(120)
            released = time.perf_counter()
            outs = [out_queue.get(timeout=600) for _ in procs]
            for proc in procs:
                proc.join(60)
            with store.engine.connect() as conn:
                from sqlalchemy import func, select

                from server.store.models import Job

                completed = conn.execute(
                    select(func.count()).select_from(Job).where(Job.status == "completed", Job.attempts == 1)
                ).scalar_one()
            store.engine.dispose()
        finally:
            cleanup()
    claims = [c for out in outs for c in out["claims"]]
    completions = [t for out in outs for t in out["completions"]]
    latencies = sorted(latency for _, latency in claims)
    empty = sorted(t for out in outs for t in out["empty"])
    return {
        "backend": backend,
        "workers": workers,
        "jobs": jobs,
        "runner": runner,
        "completed_once": completed,
        "claimed_per_min": 60.0 * len(claims) / (max(t for t, _ in claims) - released),
        "completed_per_min": 60.0 * len(completions) / (max(completions) - released),
        "claim_p50_ms": 1e3 * statistics.median(latencies),
        "claim_p95_ms": 1e3 * latencies[int(0.95 * (len(latencies) - 1))],
        "claim_max_ms": 1e3 * latencies[-1],
        "empty_claim_p50_ms": 1e3 * statistics.median(empty),
        "per_worker": sorted(len(out["claims"]) for out in outs),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=400)
    parser.add_argument("--workers", type=int, default=8)
    parser.add_argument("--runner", choices=("toy", "noop"), default="toy")
    parser.add_argument("--backends", nargs="+", choices=("sqlite", "postgresql"), default=["sqlite", "postgresql"])
    parser.add_argument(
        "--postgres-url",
        default="postgresql://postgres@127.0.0.1:5432/postgres",
        help="libpq URL of a role that may create databases",
    )
    args = parser.parse_args(argv)
    print(
        f"{'backend':<11} {'runner':<6} {'W':>2} {'jobs':>5} {'claimed/min':>12} {'completed/min':>14} "
        f"{'claim p50 ms':>13} {'p95 ms':>7} {'max ms':>7} {'empty ms':>9}  jobs per worker"
    )
    for backend in args.backends:
        r = run(backend, args.jobs, args.workers, args.runner, args.postgres_url)
        assert r["completed_once"] == args.jobs, r
        print(
            f"{r['backend']:<11} {r['runner']:<6} {r['workers']:>2} {r['jobs']:>5} {r['claimed_per_min']:>12.0f} "
            f"{r['completed_per_min']:>14.0f} {r['claim_p50_ms']:>13.2f} {r['claim_p95_ms']:>7.2f} "
            f"{r['claim_max_ms']:>7.1f} {r['empty_claim_p50_ms']:>9.2f}  {r['per_worker']}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
