"""Binding of the results storage to the job database (both backends), and workers refusing a wrong one."""

from __future__ import annotations

import multiprocessing

import pytest

from server.store import JobStore, make_engine
from server.store.storage import MARKER_NAME, ResultsStorageMismatch, bind_results_dir
from tests.support.service import service_env


def test_first_starter_binds_and_later_ones_must_match(store, tmp_path):
    shared, elsewhere = tmp_path / "shared", tmp_path / "unmounted"
    storage_id = bind_results_dir(store, shared)
    assert (shared / MARKER_NAME).read_text().strip() == storage_id and len(storage_id) == 32
    assert bind_results_dir(store, shared) == storage_id  # the same storage again (another host's view)
    assert list(shared.iterdir()) == [shared / MARKER_NAME]  # no temporary files left
    with pytest.raises(ResultsStorageMismatch, match=f"unmounted has no {MARKER_NAME}.*is the shared filesystem"):
        bind_results_dir(store, elsewhere)
    (elsewhere / MARKER_NAME).write_text("0123\n")
    with pytest.raises(ResultsStorageMismatch, match=f"holds id 0123, but .* has id {storage_id}"):
        bind_results_dir(store, elsewhere)


def _bind(url: str, results_dir: str, out) -> None:
    store = JobStore(make_engine(url))
    out.put(bind_results_dir(store, results_dir))
    store.engine.dispose()


def test_concurrent_starters_on_a_fresh_database_agree(db_url, tmp_path):
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    procs = [ctx.Process(target=_bind, args=(db_url, str(tmp_path / "results"), out)) for _ in range(4)]
    for proc in procs:
        proc.start()
    ids = {out.get(timeout=60) for _ in procs}
    for proc in procs:
        proc.join(30)
        assert proc.exitcode == 0
    assert len(ids) == 1


def test_worker_with_a_results_dir_that_is_not_the_shared_storage_refuses_to_start(db_url, tmp_path):
    import subprocess
    import sys

    bind_results_dir(JobStore(make_engine(db_url)), tmp_path / "shared")
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "ersim",
            "worker",
            "--database-url",
            db_url,
            "--results-dir",
            str(tmp_path / "local"),
            "--burst",
            "--no-migrate",
        ],
        env=service_env(),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert run.returncode == 1 and "is not the storage the server serves" in run.stderr, run.stderr
