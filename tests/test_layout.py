"""The one-way layout: the CLI finds the service's commands without importing it, and the import
contract of pyproject.toml names every API module of the server that the worker must not import."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

ROOT = Path(__file__).resolve().parents[1]


def _contract(contract_id: str) -> dict:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in config["contracts"] if c["id"] == contract_id]
    return contract


def test_worker_contract_forbids_every_server_module_but_the_shared_store():
    children = {
        f"server.{path.stem if path.is_file() else path.name}"
        for path in (ROOT / "server").iterdir()
        if (path.suffix == ".py" and path.stem != "__init__") or (path / "__init__.py").is_file()
    }
    shared = {"server.store", "server.settings"}
    assert shared <= children
    assert set(_contract("worker-uses-store")["forbidden_modules"]) == children - shared
    assert set(_contract("store-below-api")["forbidden_modules"]) == (children - shared) | {"worker"}


def test_cli_lists_the_service_commands_without_importing_the_service():
    code = (
        "import sys, ersim.cli; "
        "commands = ersim.cli.registered_commands(); "
        "assert {'serve', 'worker', 'db'} <= set(commands), commands; "
        "ersim.cli.main(['version']); "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('server', 'worker')); "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    listing = subprocess.run(
        [sys.executable, "-m", "ersim", "--help"], check=True, capture_output=True, text=True, timeout=60
    ).stdout
    assert "  serve      start the job API server with its worker processes\n" in listing
    assert "  worker     run one job worker process against a data directory\n" in listing
    assert "  db         manage the job database schema (upgrade, downgrade, current)\n" in listing
