"""How an idle worker waits for work: PostgreSQL LISTEN/NOTIFY, or plain polling.

The store sends ``NOTIFY ersim_jobs`` in every transaction that makes a job claimable (submit, sweep,
retry, release; ``server.store.db.notify_jobs_available``). A :class:`NotifyWaiter` holds one autocommit
psycopg connection in ``LISTEN ersim_jobs`` and returns as soon as a notification arrives. Expired leases
of dead workers send nothing, so the worker still claims every ``fallback_seconds`` (lease / 2 by default).
A lost connection is reopened on the next wait; while it cannot be, the waiter sleeps like a poller.
"""

from __future__ import annotations

import logging
import threading
import time

from server.store.db import JOBS_CHANNEL, libpq_conninfo

log = logging.getLogger("ersim.worker")


class PollWaiter:
    """Sleep ``poll_seconds`` between claim attempts (SQLite, or LISTEN switched off)."""

    def __init__(self, poll_seconds: float):
        self.poll_seconds = poll_seconds

    def interval(self) -> float:
        """Seconds between claim attempts while idle."""
        return self.poll_seconds

    def wait(self, timeout: float, stop: threading.Event) -> bool:
        """Wait up to ``timeout`` s (or until ``stop``); True when woken by a notification (never here)."""
        stop.wait(timeout)
        return False

    def close(self) -> None:
        pass


class NotifyWaiter:
    """Wait on PostgreSQL ``LISTEN ersim_jobs``; see the module docstring."""

    def __init__(self, database_url: str, fallback_seconds: float, reconnect_seconds: float = 1.0):
        self.conninfo = libpq_conninfo(database_url)
        self.fallback_seconds, self.reconnect_seconds = fallback_seconds, reconnect_seconds
        self._connection = None

    def interval(self) -> float:
        return self.fallback_seconds

    def _listening(self):
        import psycopg

        if self._connection is None or self._connection.closed:
            self._connection = psycopg.connect(
                self.conninfo, autocommit=True, connect_timeout=5, application_name="ersim-worker-listen"
            )
            self._connection.execute(f"LISTEN {JOBS_CHANNEL}")
        return self._connection

    def wait(self, timeout: float, stop: threading.Event) -> bool:
        """Wait up to ``timeout`` s for a notification (checking ``stop`` every 0.5 s); True when notified."""
        import psycopg

        deadline = time.monotonic() + timeout
        while not stop.is_set() and (left := deadline - time.monotonic()) > 0:
            try:
                connection = self._listening()
                for _ in connection.notifies(timeout=min(left, 0.5), stop_after=1):
                    return True
            except psycopg.Error as exc:
                log.warning("LISTEN connection lost (%s); polling until it is back", exc)
                self.close()
                stop.wait(min(left, self.reconnect_seconds))
        return False

    def close(self) -> None:
        if self._connection is not None:
            try:
                self._connection.close()
            finally:
                self._connection = None


def make_waiter(database_url: str, poll_seconds: float, lease_seconds: float, listen: bool = True):
    """NotifyWaiter on PostgreSQL (unless ``listen`` is off), PollWaiter otherwise."""
    if listen and database_url.startswith("postgresql"):
        return NotifyWaiter(database_url, fallback_seconds=max(poll_seconds, lease_seconds / 2.0))
    return PollWaiter(poll_seconds)
