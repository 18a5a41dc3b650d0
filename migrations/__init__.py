"""Alembic migrations of the job store, installed with the package: ``env.py``, ``alembic.ini``,
``script.py.mako`` and ``versions/`` (package data), found through this package's location."""
