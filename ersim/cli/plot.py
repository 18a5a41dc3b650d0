"""``ersim plot run.h5 --kind viscosity|energy|snapshot [--time T] -o out.png``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="ersim plot", description="Draw a figure of one run.")
    parser.add_argument("results", help="results file written by ersim run or the service")
    parser.add_argument("--kind", choices=["viscosity", "energy", "snapshot"], default="viscosity")
    parser.add_argument("--time", type=float, default=None, help="snapshot: frame nearest this time (default last)")
    parser.add_argument("-o", "--output", required=True, help="image file (.png or .svg)")
    args = parser.parse_args(argv)
    if Path(args.output).suffix.lower() not in (".png", ".svg"):
        print("ersim plot: -o must end in .png or .svg", file=sys.stderr)
        return 2
    if not Path(args.results).is_file():
        print(f"ersim plot: no such file: {args.results}", file=sys.stderr)
        return 2

    from ersim.analysis import plots
    from ersim.io import NotAnErsimFileError

    try:
        if args.kind == "viscosity":
            fig = plots.viscosity_traces(args.results)
        elif args.kind == "energy":
            fig = plots.energy_trace(args.results)
        else:
            fig = plots.snapshot(args.results, args.time)
    except (NotAnErsimFileError, ValueError, OSError) as exc:
        print(f"ersim plot: {exc}", file=sys.stderr)
        return 2
    print(plots.save(fig, args.output))
    return 0
