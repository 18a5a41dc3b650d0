"""Benchmark of the REST API under load: ``GET /jobs/{id}`` latency while W workers drain a queue of toy jobs.

Run: ``python -m benchmarks.bench_api [--jobs 40] [--workers 4] [--pollers 2]``. It starts a real
``ersim serve`` (SQLite, HDF5 results in a temporary data directory) whose workers run the tests' toy
model (``tests.support.toy_runner``; 20 outputs, a checkpoint every 5), submits ``--jobs`` jobs, and while
they drain ``--pollers`` threads read every fifth job in a loop. It reports the drain time (first poll to
the last completion) and the latency of the reads (median, 95th percentile, max). Target: median under
500 ms with 4 workers and 2 pollers on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import sqlite3
import statistics
import tempfile
import threading
import time
from pathlib import Path

SMALL = {"n_particles": 4, "duration": 1.0, "output_interval": 0.05}


def _completed(data_dir: Path) -> int:
    with sqlite3.connect(data_dir / "ersim.db") as conn:
        return conn.execute("SELECT count(*) FROM jobs WHERE status = 'completed'").fetchone()[0]


def run(jobs: int = 40, workers: int = 4, pollers: int = 2) -> dict:
    """Drain ``jobs`` toy jobs on a server with ``workers`` workers; returns the drain time and read latencies."""
    from tests.support.service import ServerProcess, wait_for

    with tempfile.TemporaryDirectory(prefix="ersim-bench-api-") as tmp:
        server = ServerProcess(Path(tmp) / "data", workers=workers).start()
        latencies: list[float] = []
        try:
            with server.client() as http:
                ids = [http.post("/jobs", json={**SMALL, "seed": i}).json()["id"] for i in range(jobs)]
                done = threading.Event()

                def poll():
                    with server.client() as poller:
                        while not done.is_set():
                            for job_id in ids[::5]:
                                started = time.perf_counter()
                                poller.get(f"/jobs/{job_id}").raise_for_status()
                                latencies.append(time.perf_counter() - started)

                threads = [threading.Thread(target=poll) for _ in range(pollers)]
                started = time.perf_counter()
                for thread in threads:
                    thread.start()
                wait_for(
                    lambda: _completed(server.data_dir) == jobs,
                    600,
                    interval=0.2,
                    what=f"{jobs} completed jobs",
                )
                drain = time.perf_counter() - started
                done.set()
                for thread in threads:
                    thread.join()
        finally:
            server.stop()
    latencies.sort()
    return {
        "jobs": jobs,
        "workers": workers,
        "drain_s": drain,
        "reads": len(latencies),
        "p50_ms": 1e3 * statistics.median(latencies),
        "p95_ms": 1e3 * latencies[int(0.95 * (len(latencies) - 1))],
        "max_ms": 1e3 * latencies[-1],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=40)
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--pollers", type=int, default=2)
    args = parser.parse_args(argv)
    r = run(args.jobs, args.workers, args.pollers)
    print(
        f"{r['jobs']} jobs / {r['workers']} workers drained in {r['drain_s']:.1f} s; GET /jobs/{{id}} under load: "
        f"n={r['reads']} p50={r['p50_ms']:.1f} ms p95={r['p95_ms']:.1f} ms max={r['max_ms']:.1f} ms (target p50 < 500 ms)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
