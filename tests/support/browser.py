"""Debian's headless Chromium for the web tests (driven by the ``playwright`` package), and where screenshots go."""

from __future__ import annotations

import os
from pathlib import Path

from tests.support import ROOT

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
