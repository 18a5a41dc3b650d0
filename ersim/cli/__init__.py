"""The ``ersim`` command: a thin dispatcher to one module per sub-command.

The core's commands are the modules of this package (``ersim.cli.<module>:main``); commands of other
parts (the job service's ``serve``, ``worker`` and ``db``) are registered as entry points of the group
``ersim.commands`` in pyproject.toml and found through the installed package's metadata, so the CLI never
imports the service. Each command is a function that takes the remaining argument list and returns an
exit code; a module is imported only when its command runs, so ``ersim summary`` does not pay for the
server's imports.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable
from importlib.metadata import entry_points

#: Entry-point group of the commands contributed by other parts of the project.
COMMAND_GROUP = "ersim.commands"

#: The core's commands: name -> (module of this package with a ``main(argv)``, help line).
CORE_COMMANDS: dict[str, tuple[str, str]] = {
    "version": ("version", "print the ersim version"),
    "summary": ("summary", "time-averaged rheology (mean +- 95% CI) of a results file"),
    "run": ("run", "run one simulation config into an HDF5 results file"),
    "plot": ("plot", "draw viscosity traces, the energy trace or a snapshot of a run"),
    "reproduce": ("reproduce", "rerun the paper's cases (table2, table4, fig4) beside its numbers"),
}

Command = Callable[[list[str]], int | None]


def registered_commands() -> dict:
    """The entry points of COMMAND_GROUP by name (a core command's name is not overridden)."""
    return {ep.name: ep for ep in entry_points(group=COMMAND_GROUP) if ep.name not in CORE_COMMANDS}


def help_line(command: Callable) -> str:
    """The first line of a command's docstring as the listing shows it (lower-case start, no full stop)."""
    line = (command.__doc__ or "").strip().split("\n")[0].strip().rstrip(".")
    return line[:1].lower() + line[1:]


def _usage() -> str:
    lines = {name: help_text for name, (_, help_text) in CORE_COMMANDS.items()}
    lines |= {name: help_line(ep.load()) for name, ep in registered_commands().items()}
    width = max(len(name) for name in lines)
    out = ["usage: ersim COMMAND [ARGS...]", "", "commands:"]
    out += [f"  {name.ljust(width)}  {text}" for name, text in sorted(lines.items())]
    return "\n".join(out)


def _command(name: str) -> Command | None:
    if name in CORE_COMMANDS:
        return importlib.import_module(f"{__name__}.{CORE_COMMANDS[name][0]}").main
    registered = registered_commands().get(name)
    return None if registered is None else registered.load()


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    name, rest = args[0], args[1:]
    func = _command(name)
    if func is None:
        print(f"ersim: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    try:
        return int(func(rest) or 0)
    except KeyboardInterrupt:
        print("ersim: interrupted", file=sys.stderr)
        return 130
