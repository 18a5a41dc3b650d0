"""The whole test suite (``make test``); ``make test-fast`` runs the unit tier, ``-m "not slow"``.

Tiers: tests marked ``slow`` start real processes (``ersim serve``, workers, Chromium, a wheel build) or
integrate long trajectories; the rest run in-process in about a minute. Helpers live in the ``tests.support``
package (the checkout is on pytest's ``pythonpath``); fixtures of one directory live in its own conftest.
"""

from __future__ import annotations

import os

#: Environment settings that stay: the shared numerical-table cache and the tests' own settings.
KEPT_SETTINGS = ("ERSIM_CACHE_DIR", "ERSIM_TEST_")


def pytest_configure(config):
    """Clear the developer's ``ERSIM_*`` settings, so no test talks to their server, database or data."""
    for name in [name for name in os.environ if name.startswith("ERSIM_") and not name.startswith(KEPT_SETTINGS)]:
        del os.environ[name]
