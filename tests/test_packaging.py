"""The built wheel is complete: installed into a fresh venv, ``ersim db upgrade`` migrates a new SQLite file.

The wheel is built from a copy of the sources (no build artefacts in the checkout) and installed without
dependencies into a new venv outside the repository; the third-party packages come from this interpreter's
site-packages through a ``.pth`` line, so only ``ersim``, ``server``, ``worker`` and ``migrations`` come from
the wheel, which the test checks by their ``__file__``.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
from alembic.script import ScriptDirectory

from server.store.migrate import alembic_config

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("ersim", "server", "worker", "migrations")
SOURCES = ("pyproject.toml", "README.md", *PACKAGES)


def _run(args, **kwargs) -> str:
    done = subprocess.run(args, capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{args} exited with {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def _clean_env(home: Path) -> dict[str, str]:
    """This environment less PYTHONPATH and ERSIM_* settings (nothing points into the repository)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH" and not k.startswith("ERSIM_")}
    env["HOME"] = str(home)
    return env


@pytest.mark.slow
def test_wheel_in_a_fresh_venv_migrates_a_new_database(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in SOURCES:
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(
            ROOT / name,
            source / name,
            **({"ignore": shutil.ignore_patterns("__pycache__")} if name in PACKAGES else {}),
        )
    env = _clean_env(tmp_path)
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(tmp_path / "dist"), str(source)],
        env=env,
        cwd=tmp_path,
    )
    (wheel,) = (tmp_path / "dist").glob("ersim-*.whl")

    target = tmp_path / "venv"
    venv.create(target, with_pip=False)
    python = target / "bin" / "python"
    _run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--quiet", str(wheel)],
        env=env,
        cwd=tmp_path,
    )
    site = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], env=env).strip())
    (site / "third_party.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # appended after the wheel's

    work = tmp_path / "elsewhere"
    work.mkdir()
    files = _run(
        [str(python), "-c", f"import {', '.join(PACKAGES)}; " + "; ".join(f"print({p}.__file__)" for p in PACKAGES)],
        env=env,
        cwd=work,
    )
    for package, file in zip(PACKAGES, files.split()):
        assert Path(file).is_relative_to(site), f"{package} imported from {file}, not from the wheel"

    database = work / "jobs.db"
    url = f"sqlite:///{database}"
    head = ScriptDirectory.from_config(alembic_config(url)).get_current_head()
    ersim = str(target / "bin" / "ersim")
    assert _run([ersim, "db", "current", "--database-url", url], env=env, cwd=work).split() == ["base"]
    assert _run([ersim, "db", "upgrade", "--database-url", url], env=env, cwd=work).split() == [head]
    assert _run([ersim, "db", "current", "--database-url", url], env=env, cwd=work).split() == [head]
    with sqlite3.connect(database) as conn:
        assert conn.execute("SELECT version_num FROM alembic_version").fetchall() == [(head,)]
        tables = {name for (name,) in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"jobs", "sweeps", "workers"} <= tables
