"""Fixtures of the dashboard and plot tests: real ``ersim serve`` processes and Debian's headless Chromium.

Servers come from ``tests.support.service`` (real CLI on 127.0.0.1, SQLite, HDF5 results). The browser is
``/usr/bin/chromium`` (Debian package ``chromium``) driven by the ``playwright`` package; without either,
browser tests skip with the install commands. Screenshots go to ``test-artifacts/web/``.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from tests.support.browser import ARTIFACTS, CHROMIUM, CHROMIUM_ARGS, INSTALL_HINT


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return ARTIFACTS


@pytest.fixture(scope="session")
def browser():
    """Headless Debian Chromium under playwright (skips with install instructions when missing)."""
    executable = (
        str(CHROMIUM)
        if CHROMIUM.exists()
        else None
        if "ERSIM_TEST_CHROMIUM" in os.environ
        else shutil.which("chromium")
    )
    if executable is None:
        pytest.skip(f"browser tests need Debian's Chromium at {CHROMIUM}: {INSTALL_HINT}")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip(f"browser tests need the playwright package: {INSTALL_HINT}")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


class ConsoleLog:
    """Console messages, uncaught page errors and failed (status >= 400) responses of one page."""

    def __init__(self, page):
        self.messages, self.page_errors, self.failed = [], [], []
        page.on("console", lambda message: self.messages.append((message.type, message.text)))
        page.on("pageerror", lambda error: self.page_errors.append(str(error)))
        page.on(
            "response",
            lambda response: (
                response.status >= 400 and self.failed.append((response.status, response.request.method, response.url))
            ),
        )

    def errors(self, allowed=()) -> list[str]:
        """Error messages and page errors, less those containing one of the ``allowed`` substrings."""
        found = [text for kind, text in self.messages if kind == "error"] + self.page_errors
        return [text for text in found if not any(part in text for part in allowed)]


@pytest.fixture
def page(browser):
    """A fresh 1280 x 900 page with its console log at ``page.console``."""
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    page = context.new_page()
    page.console = ConsoleLog(page)
    page.set_default_timeout(15_000)
    yield page
    context.close()
