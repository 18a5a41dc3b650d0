"""``ersim version``: print the ersim version."""

from __future__ import annotations

from ersim import __version__


def main(argv: list[str]) -> int:
    print(__version__)
    return 0
