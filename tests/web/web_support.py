"""Shared helpers of the web tests (a uniquely named module: tests/service has its own ``conftest``)."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
ARTIFACTS = ROOT / "test-artifacts" / "web"
#: Debian's Chromium; ERSIM_TEST_CHROMIUM names another executable.
CHROMIUM = Path(os.environ.get("ERSIM_TEST_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
INSTALL_HINT = (
    "apt-get install -y chromium chromium-driver (as root) and "
    ".venv/bin/pip install playwright (never `playwright install`)"
)


def _load_service_helpers():
    """tests/service/conftest.py as a plain module (its fixtures stay its own; its siblings importable)."""
    service_dir = ROOT / "tests" / "service"
    if str(service_dir) not in sys.path:
        sys.path.insert(0, str(service_dir))
    spec = importlib.util.spec_from_file_location("service_conftest", service_dir / "conftest.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


service = _load_service_helpers()
ServerProcess = service.ServerProcess
wait_for = service.wait_for
