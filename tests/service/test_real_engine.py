"""The service wired to the real simulation engine (ersim.simulation.run_simulation), on a tiny system."""

from __future__ import annotations

import numpy as np
import pytest

from ersim import io, simulation
from ersim.analysis import rheology_summary
from ersim.config import SimulationConfig
from server.store.queue import resolve_result_path
from tests.support.service import ServerProcess, result_file, wait_for
from worker.loop import Worker

pytestmark = pytest.mark.slow  # the real engine under a real ersim serve

CONFIG = {"n_particles": 4, "area_fraction": 0.2, "mason": 1.0, "duration": 0.3, "output_interval": 0.05, "seed": 2}


@pytest.fixture
def backend() -> str:
    """The real engine's stop and resume need one backend (the queue contract covers both)."""
    return "sqlite"


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run of CONFIG."""
    path = tmp_path_factory.mktemp("real") / "reference.h5"
    progress = simulation.run_simulation(SimulationConfig(**CONFIG), path)
    assert progress.finished
    return path


def assert_matches(path, reference) -> None:
    got, want = io.read_observables(path), io.read_observables(reference)
    for name in want:
        np.testing.assert_array_equal(got[name]["step"], want[name]["step"])
        np.testing.assert_allclose(got[name]["value"], want[name]["value"], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        io.read_trajectory(path)["positions"], io.read_trajectory(reference)["positions"], rtol=1e-12, atol=1e-12
    )


def test_server_runs_the_real_engine(tmp_path, reference):
    server = ServerProcess(tmp_path / "data", workers=1, ERSIM_RUNNER="ersim.simulation:run_simulation").start()
    try:
        with server.client() as http:
            job_id = http.post("/jobs", json=CONFIG).json()["id"]
            job = wait_for(
                lambda: (j := http.get(f"/jobs/{job_id}").json())["status"] in ("completed", "failed") and j,
                240,
                interval=0.3,
                what="real run finished",
            )
            assert job["status"] == "completed", job["error"]
            rheology = http.get(f"/jobs/{job_id}/rheology").json()
    finally:
        server.stop()
    expected = rheology_summary(reference)["values"]
    for name, item in expected.items():
        assert rheology["values"][name]["mean"] == pytest.approx(item["mean"], rel=1e-10, abs=1e-14)
    assert_matches(result_file(server.data_dir / "results", job_id), reference)


def test_real_run_stopped_at_a_checkpoint_resumes_to_the_same_result(store, tmp_path, reference):
    job, _ = store.submit(SimulationConfig(**CONFIG))
    first = Worker(store, tmp_path, lease_seconds=30, heartbeat_seconds=1)
    seen = []

    def stop_after_three(config, path, *, resume, on_checkpoint):
        def watched(progress):
            seen.append(progress.time)
            if len(seen) == 3:
                first.stop_event.set()
            return on_checkpoint(progress)

        return simulation.run_simulation(config, path, resume=resume, on_checkpoint=watched)

    first._runner = stop_after_three
    assert first.run_once()
    paused = store.get(job.id)
    assert paused.status == "queued" and 0 < paused.progress_fraction < 1
    assert Worker(store, tmp_path, lease_seconds=30, heartbeat_seconds=1).run_once()
    assert store.get(job.id).status == "completed"
    assert_matches(resolve_result_path(tmp_path, paused.result_path), reference)
