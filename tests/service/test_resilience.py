"""Failure handling of the running service: many workers, kill -9 of a worker, server restart."""

from __future__ import annotations

import errno
import os
import signal
import sqlite3
import threading
import time
from collections import Counter

import numpy as np
import pytest

from ersim import io
from tests.support.service import ServerProcess, assert_same_as_uninterrupted, fill_disk, result_file, run_log, wait_for

pytestmark = pytest.mark.slow  # real ersim serve processes, killed and restarted

SMALL = {"n_particles": 4, "duration": 1.0, "output_interval": 0.05}
MEDIUM = {"n_particles": 5, "duration": 6.0, "output_interval": 0.05}  # 120 outputs, 24 checkpoints


def rows(data_dir, query: str) -> list:
    with sqlite3.connect(data_dir / "ersim.db") as conn:
        return conn.execute(query).fetchall()


def test_four_workers_drain_forty_jobs_without_running_any_twice(tmp_path):
    # drain time and GET latency under this load: benchmarks/bench_api.py
    log_path = tmp_path / "runs.log"
    server = ServerProcess(tmp_path / "data", workers=4, ERSIM_TOY_RUN_LOG=str(log_path)).start()
    statuses: list[int] = []
    try:
        with server.client() as http:
            ids = [http.post("/jobs", json={**SMALL, "seed": i}).json()["id"] for i in range(40)]
            done = threading.Event()

            def poll():  # GET /jobs/{id} while the workers drain the queue
                with server.client() as poller:
                    while not done.is_set():
                        statuses.extend(poller.get(f"/jobs/{job_id}").status_code for job_id in ids[::5])

            pollers = [threading.Thread(target=poll) for _ in range(2)]
            for thread in pollers:
                thread.start()
            wait_for(
                lambda: rows(server.data_dir, "SELECT count(*) FROM jobs WHERE status = 'completed'")[0][0] == 40,
                120,
                interval=0.2,
                what="40 completed jobs",
            )
            done.set()
            for thread in pollers:
                thread.join()
    finally:
        server.stop()
    table = rows(
        server.data_dir, "SELECT id, status, attempts, lost_leases, failures, lease_owner, result_path FROM jobs"
    )
    assert [(r[1], r[2], r[3], r[4]) for r in table] == [("completed", 1, 0, 0)] * 40
    owners = Counter(r[5] for r in table)
    assert len(owners) >= 2, owners  # the work really was shared
    runs = run_log(log_path)
    assert sorted(name for name, _, _ in runs) == sorted(os.path.basename(r[6]) for r in table)  # each once
    assert all(k == 0 for _, _, k in runs)
    for _, _, _, _, _, _, result_path in table:
        steps = io.read_observables(server.data_dir / "results" / result_path, names=["eta_T"])["eta_T"]["step"]
        assert len(steps) == 21 and np.all(np.diff(steps) > 0)
    assert statuses and set(statuses) == {200}  # the API answered throughout the drain


def test_killed_worker_job_resumes_elsewhere_with_identical_numbers(tmp_path):
    log_path = tmp_path / "runs.log"
    server = ServerProcess(
        tmp_path / "data", workers=2, ERSIM_TOY_RUN_LOG=str(log_path), ERSIM_TOY_OUTPUT_SECONDS="0.02"
    ).start()
    try:
        with server.client() as http:
            job_id = http.post("/jobs", json={**MEDIUM, "seed": 5}).json()["id"]
            job = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] >= 0.2 and j,
                60,
                what="20% progress",
            )
            victim = int(job["worker"].split(":")[1])
            os.kill(victim, signal.SIGKILL)
            killed_at = job["progress"]["fraction"]
            after_crash = http.get(f"/jobs/{job_id}/observables", params={"names": "eta_T"})
            assert after_crash.status_code == 200  # the killed writer left a readable file
            assert len(after_crash.json()["series"]["eta_T"]["time"]) >= killed_at * 120
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] in ("completed", "failed") and j,
                60,
                what="completion after the kill",
            )
            assert done["status"] == "completed", done["error"]
            assert (done["attempts"], done["lost_leases"], done["failures"]) == (2, 1, 0)
            assert int(done["worker"].split(":")[1]) != victim
            server.wait_healthy(30, workers=2)  # the supervisor replaced the killed worker
            assert "exited with -9" in server.log()
    finally:
        server.stop()
    path = result_file(server.data_dir / "results", job_id)
    runs = [r for r in run_log(log_path) if r[0] == path.name]
    assert len(runs) == 2 and runs[0][1] == victim and runs[0][2] == 0
    assert 0 < runs[1][2] <= killed_at * 120 + 5  # resumed from a checkpoint, not from the start
    assert_same_as_uninterrupted(path, {**MEDIUM, "seed": 5}, tmp_path)


def test_server_restart_with_jobs_queued_and_running(tmp_path):
    data_dir = tmp_path / "data"
    server = ServerProcess(data_dir, workers=2, ERSIM_TOY_OUTPUT_SECONDS="0.03").start()  # > 3.6 s per job
    with server.client() as http:
        ids = [http.post("/jobs", json={**MEDIUM, "seed": 20 + i}).json()["id"] for i in range(3)]
        wait_for(
            lambda: sum(http.get(f"/jobs/{i}").json()["progress"]["fraction"] > 0 for i in ids) == 2,
            60,
            what="two jobs running",
        )
    assert server.stop(signal.SIGTERM) == 0
    statuses = rows(data_dir, "SELECT status, attempts, lease_token FROM jobs ORDER BY id")
    assert statuses == [("queued", 0, None)] * 3  # running jobs were released at a checkpoint
    assert rows(data_dir, "SELECT count(*) FROM workers") == [(0,)]
    partial = [r[0] for r in rows(data_dir, "SELECT progress_fraction FROM jobs ORDER BY id")]
    assert sum(0 < f < 1 for f in partial) == 2

    restarted = ServerProcess(data_dir, workers=2).start()
    try:
        with restarted.client() as http:
            for job_id in ids:
                job = wait_for(
                    lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j,
                    90,
                    what=f"job {job_id} completed after restart",
                )
                assert (job["attempts"], job["lost_leases"], job["failures"]) == (1, 0, 0)
    finally:
        restarted.stop()
    for i, job_id in enumerate(ids):
        if 0 < partial[i] < 1:  # the runs interrupted by the restart
            assert_same_as_uninterrupted(
                result_file(data_dir / "results", job_id), {**MEDIUM, "seed": 20 + i}, tmp_path
            )


def process_gone(pid: int) -> bool:
    """True when ``pid`` has exited (a zombie waiting for its reaper counts as exited)."""
    try:
        with open(f"/proc/{pid}/status") as status:
            return any(line.startswith("State:") and "Z" in line.split()[1] for line in status)
    except FileNotFoundError:
        return True


def test_workers_of_a_hard_killed_server_release_their_jobs(tmp_path):
    data_dir = tmp_path / "data"
    server = ServerProcess(data_dir, workers=1, ERSIM_TOY_OUTPUT_SECONDS="0.02").start()
    with server.client() as http:
        job_id = http.post("/jobs", json={**MEDIUM, "seed": 40}).json()["id"]
        job = wait_for(
            lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] > 0 and j, 60, what="job running"
        )
    worker_pid = int(job["worker"].split(":")[1])
    server.stop(signal.SIGKILL)
    wait_for(lambda: process_gone(worker_pid), 30, what="orphaned worker exit")
    assert rows(data_dir, "SELECT status, attempts, lost_leases FROM jobs") == [("queued", 0, 0)]
    restarted = ServerProcess(data_dir, workers=1).start()
    try:
        with restarted.client() as http:
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j,
                60,
                what="completed after restart",
            )
        assert (done["attempts"], done["lost_leases"]) == (1, 0)
    finally:
        restarted.stop()
    assert_same_as_uninterrupted(result_file(data_dir / "results", job_id), {**MEDIUM, "seed": 40}, tmp_path)


def problem_detail(response, status: int) -> str:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    return response.json()["detail"]


def test_a_full_disk_is_an_error_and_workers_stop_until_space_is_freed(small_disk):
    server = ServerProcess(small_disk / "data", workers=1).start()
    try:
        with server.client() as http:
            assert http.post("/jobs", json=SMALL).status_code == 202
            filler = fill_disk(small_disk)
            answers = [http.post("/jobs", json={**SMALL, "seed": seed}) for seed in range(1, 4)]
            assert {a.status_code for a in answers} <= {202, 507} and 507 in {a.status_code for a in answers}
            refused = [a for a in answers if a.status_code == 507]
            assert all("job store is out of disk space" in problem_detail(a, 507) for a in refused)
            assert "out of disk space" in problem_detail(http.get("/healthz"), 507)
            wait_for(lambda: "stopping, not retrying: the job database is full" in server.log(), 20, what="worker stop")
            filler.unlink()
            job_id = http.post("/jobs", json={**SMALL, "seed": 9}).json()["id"]
            server.wait_healthy(90)  # the supervisor restarted the worker
            done = wait_for(lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "completed" and j, 60)
            assert done["attempts"] == 1
    finally:
        server.stop()


def test_a_read_only_store_is_not_transient():
    from sqlalchemy import create_engine, text
    from sqlalchemy.exc import OperationalError

    from server.errors import storage_error
    from server.store.db import is_transient, storage_failure

    engine = create_engine("sqlite://")  # in memory; query_only makes it refuse writes as a read-only file does
    with engine.connect() as conn:
        conn.execute(text("PRAGMA query_only = ON"))
        with pytest.raises(OperationalError) as caught:
            conn.execute(text("CREATE TABLE t (x INTEGER)"))
    assert storage_failure(caught.value) == "read-only" and not is_transient(caught.value), caught.value
    assert storage_error(caught.value).status == 503
    assert storage_error(OSError(errno.EROFS, "Read-only file system")).detail.startswith("the job store is read-only")


def test_a_deleted_database_is_reported_and_a_new_store_keeps_off_the_old_files(tmp_path):
    data_dir = tmp_path / "data"
    server = ServerProcess(data_dir, workers=1).start()
    try:
        with server.client() as http:
            old = http.post("/jobs", json={**SMALL, "seed": 1}).json()["id"]
            wait_for(lambda: http.get(f"/jobs/{old}").json()["status"] == "completed", 60, what="old job completed")
            for suffix in ("", "-wal", "-shm"):
                (data_dir / f"ersim.db{suffix}").unlink(missing_ok=True)
            assert "deleted or replaced" in problem_detail(http.get("/healthz"), 503)
            assert "deleted or replaced" in problem_detail(http.post("/jobs", json={**SMALL, "seed": 2}), 503)
            wait_for(lambda: "stopping, not retrying: StoreReplaced" in server.log(), 20, what="worker stop")
    finally:
        server.stop()
    (old_file,) = (data_dir / "results").glob("job-*.h5")
    restarted = ServerProcess(data_dir, workers=1).start()  # a new, empty store on the same results directory
    try:
        with restarted.client() as http:
            new = http.post("/jobs", json={**SMALL, "seed": 2}).json()["id"]
            assert new == old
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{new}").json())["status"] in ("completed", "failed") and j, 60
            )
            assert (done["status"], done["attempts"]) == ("completed", 1), done["error"]
    finally:
        restarted.stop()
    new_file = next(p for p in (data_dir / "results").glob("job-*.h5") if p != old_file)
    assert io.read_config(old_file)["seed"] == 1 and io.read_config(new_file)["seed"] == 2
    assert_same_as_uninterrupted(new_file, {**SMALL, "seed": 2}, tmp_path)


def test_a_writer_stopped_by_a_full_disk_leaves_a_consistent_closed_file(small_disk, tmp_path):
    """The results directory (only) fills up under a running job: HDF5 cannot flush, the worker records a
    retryable failure and exits (HDF5 cannot close a file whose flush failed); once space is freed the job
    resumes and its downloaded file opens with plain h5py and equals an uninterrupted run."""
    import h5py

    config = {**MEDIUM, "n_particles": 200, "seed": 8}  # 64 KiB chunks of 13 frames: the file grows as it runs
    data_dir = tmp_path / "data"
    data_dir.mkdir()
    (data_dir / "results").symlink_to(small_disk)  # the database stays on the roomy disk
    server = ServerProcess(data_dir, workers=1, ERSIM_TOY_OUTPUT_SECONDS="0.02").start()
    try:
        with server.client() as http:
            job_id = http.post("/jobs", json={"config": config, "max_attempts": 20}).json()["id"]
            wait_for(lambda: http.get(f"/jobs/{job_id}").json()["progress"]["fraction"] > 0.1, 60, what="progress")
            filler = fill_disk(small_disk)
            failed = wait_for(lambda: (j := http.get(f"/jobs/{job_id}").json())["failures"] >= 1 and j, 30)
            filler.unlink()
            assert "No space left on device" in failed["error"] or "errno = 28" in failed["error"], failed["error"]
            done = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] in ("completed", "failed") and j, 90
            )
            assert done["status"] == "completed", done["error"]
            download = http.get(f"/jobs/{job_id}/result.h5")
            assert download.status_code == 200
    finally:
        server.stop()
    path = tmp_path / "downloaded.h5"
    path.write_bytes(download.content)
    with h5py.File(path, "r") as f:  # plain h5py, no SWMR: the writer closed the file
        assert "observables/eta_T/value" in f
    assert_same_as_uninterrupted(path, config, tmp_path)
    log = server.log_path.read_text()
    assert "results storage failed" in log and "exited with 4" in log and "exited with -11" not in log, log


def test_the_file_of_a_job_whose_writer_died_downloads_as_a_closed_file(tmp_path):
    """kill -9 of the worker on the job's last allowed attempt: the job fails with its file still marked
    "open for SWMR write"; the download is a closed copy as of the last checkpoint."""
    import h5py

    server = ServerProcess(tmp_path / "data", workers=1, ERSIM_TOY_OUTPUT_SECONDS="0.02").start()
    try:
        with server.client() as http:
            job_id = http.post("/jobs", json={"config": {**MEDIUM, "seed": 6}, "max_attempts": 1}).json()["id"]
            job = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["progress"]["fraction"] > 0.2 and j,
                60,
                what="progress",
            )
            os.kill(int(job["worker"].split(":")[1]), signal.SIGKILL)
            failed = wait_for(lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] == "failed" and j, 60)
            assert "lease lost" in failed["error"]
            on_disk = result_file(server.data_dir / "results", job_id)
            with pytest.raises(OSError, match="already open for"):
                h5py.File(on_disk, "r").close()  # what a plain reader of the file itself meets
            download = http.get(f"/jobs/{job_id}/result.h5")
            assert download.status_code == 200
    finally:
        server.stop()
    path = tmp_path / "downloaded.h5"
    path.write_bytes(download.content)
    with h5py.File(path, "r") as f:
        n = f["observables/eta_T/step"].shape[0]
    progress = io.read_progress(path)
    assert n >= 0.2 * 120 and progress["step"] == progress["checkpoint_step"]  # cut at the last checkpoint


RESULT_READS = ("rheology", "observables", "trajectory", "structure", "plots/viscosity.png", "result.h5")


def test_damaged_or_deleted_results_files_are_clear_errors_and_hang_nothing(tmp_path):
    """A completed job's file truncated to half, one with random bytes over its superblock, one with random
    bytes over the object header of its eta_T series, one deleted: every results read of each (for the third:
    every read that meets eta_T) answers 410 at once, naming the job and no server path; a sound job still
    answers; SIGTERM still stops the server."""
    import h5py
    import numpy as np

    server = ServerProcess(tmp_path / "data", workers=1, ERSIM_RESULTS_READ_SECONDS="20").start()
    rng = np.random.default_rng(15)
    try:
        with server.client() as http:
            ids = [http.post("/jobs", json={**SMALL, "seed": seed}).json()["id"] for seed in range(5)]
            for job_id in ids:
                wait_for(lambda: http.get(f"/jobs/{job_id}").json()["status"] == "completed", 60, what="completed")
            files = [result_file(server.data_dir / "results", job_id) for job_id in ids]
            os.truncate(files[0], files[0].stat().st_size // 2)
            with open(files[1], "r+b") as handle:
                handle.seek(8)  # past the signature: the superblock and what follows
                handle.write(rng.bytes(4096))
            with h5py.File(files[2], "r") as f:
                header = h5py.h5o.get_info(f["observables/eta_T/value"].id).addr
            with open(files[2], "r+b") as handle:
                handle.seek(header)
                handle.write(rng.bytes(64))
            files[3].unlink()
            every = RESULT_READS
            eta_t = ("rheology", "observables", "plots/viscosity.png", "result.h5")  # the reads that meet eta_T
            cases = [(ids[0], "is damaged (", every), (ids[1], "is damaged (", every), (ids[2], "is damaged (", eta_t)]
            for job_id, what, resources in [*cases, (ids[3], "are gone", every)]:
                for resource in resources:
                    started = time.monotonic()
                    detail = problem_detail(http.get(f"/jobs/{job_id}/{resource}"), 410)
                    assert time.monotonic() - started < 10.0, (job_id, resource)
                    assert f"job {job_id}" in detail and what in detail and "retry" not in detail, detail
                    assert str(tmp_path) not in detail and "/tmp" not in detail, detail
            sound = http.get(f"/jobs/{ids[4]}/rheology")
            assert sound.status_code == 200 and sound.json()["window"]["n_samples"] > 0
            assert http.get("/healthz").status_code == 200
    finally:
        started = time.monotonic()
        assert server.stop(signal.SIGTERM) == 0
        assert time.monotonic() - started < 20.0
