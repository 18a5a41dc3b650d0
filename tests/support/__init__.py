"""Helpers of the test suite, imported as ``tests.support.<module>`` (the checkout is on pytest's ``pythonpath``).

``service``: real ``ersim serve`` / ``ersim worker`` processes and polling; ``toy_runner``: a deterministic
stand-in for the simulation runner; ``pg``: a real PostgreSQL server; ``browser``: Debian's Chromium.
"""

from pathlib import Path

#: The repository root (the checkout under test).
ROOT = Path(__file__).resolve().parents[2]
