"""``ersim reproduce table2|table4|fig4|convergence``: rerun the paper's cases and print ours beside the paper's.

Cases are those of Tables II-IV of Bonnecaze & Brady (1992) (``../shared/reference/*.csv`` in the
repository's workspace; a copy of the numbers ships in ``ersim/data``): N = 25, phi_A = 0.4,
eps_p/eps = 4, square cell, Ma = inf ... 1e-4, with and without near-field electrostatics; N = 49 and
the 2:1 box of 50 with ``--large``. Each case runs in its own process into ``OUTDIR/<case>.h5``
(an existing complete file is reused, a partial one resumed); ``--seeds`` runs every case once per seed
(``OUTDIR/<case>_seed<k>.h5`` after the first) and reports the mean over the seeds with the Student-t
interval of their scatter, ``--transient`` sets the start of the averaging window. Start-up: random
(Ma >= 1e-3) or the chained configuration of paper Fig. 4(b) (Ma < 1e-3), as in the paper. ``convergence`` runs one case
under varied numerical choices (:mod:`ersim.convergence`).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.special import stdtrit

from ersim.config import DEFAULT_CONTACT_GAP, SimulationConfig

VISCOSITIES = ("eta_T", "eta_H", "eta_SP", "eta_xF", "eta_ER")
NORMAL_STRESSES = ("chi_T", "chi_H", "chi_ER")


@dataclass(frozen=True)
class PaperCase:
    """One row of Table II (and, where printed, Table IV) with the paper's values."""

    n: int
    cell: str
    near_field: bool
    mason: float
    duration: float
    paper: dict  # name -> (mean, ci95 or None)

    @property
    def name(self) -> str:
        ma = "inf" if math.isinf(self.mason) else f"{self.mason:.0e}".replace("e-0", "e-")
        return f"n{self.n}_{self.cell}_{'nf' if self.near_field else 'ff'}_ma{ma}"

    def config(self, duration: float | None, seed: int, output_interval: float) -> SimulationConfig:
        return SimulationConfig(
            n_particles=self.n,
            area_fraction=0.4,
            eps_ratio=4.0,
            mason="inf" if math.isinf(self.mason) else self.mason,
            near_field=self.near_field,
            duration=duration if duration is not None else self.duration,
            seed=seed,
            cell_aspect=2.0 if self.cell == "rect_2x1" else 1.0,
            output_interval=output_interval,
            initial="chained" if self.mason < 1e-3 else "random",
        )


def _read_csv(name: str) -> list[dict]:
    text = resources.files("ersim.data").joinpath(name).read_text()
    rows = [line for line in text.splitlines() if line and not line.startswith("#")]
    return list(csv.DictReader(rows))


def _num(value: str) -> float | None:
    return None if value in ("", None) else float(value)


def paper_cases() -> list[PaperCase]:
    """All rows of Tables II/III, with Table IV's normal stresses attached where printed."""
    chi = {(row["near_field"] == "yes", float(row["Ma"])): row for row in _read_csv("table4_normal_stress.csv")}
    cases = []
    for row in _read_csv("table2_viscosities.csv"):
        near_field = row["near_field"] == "yes"
        mason = float(row["Ma"])
        paper = {}
        for name, ci in (("eta_T", "ci_T"), ("eta_H", "ci_H"), ("eta_SP", "ci_SP"), ("eta_xF", "ci_xF")):
            paper[name] = (float(row[name]), _num(row[ci]))
        paper["eta_ER"] = (float(row["eta_ER"]), None)
        if int(row["n"]) == 25 and (near_field, mason) in chi:
            c = chi[(near_field, mason)]
            for name, ci in (("chi_T", "ci_T"), ("chi_H", "ci_H"), ("chi_ER", "ci_ER")):
                paper[name] = (float(c[name]), _num(c[ci]))
        cases.append(PaperCase(int(row["n"]), row["cell"], near_field, mason, float(row["T"]), paper))
    return cases


def select_cases(large: bool, near_field: str, masons: list[float] | None) -> list[PaperCase]:
    chosen = []
    for case in paper_cases():
        if case.n != 25 and not large:
            continue
        if (near_field == "no" and case.near_field) or (near_field == "yes" and not case.near_field):
            continue
        if masons is not None and not any(
            (math.isinf(m) and math.isinf(case.mason)) or (not math.isinf(m) and math.isclose(m, case.mason))
            for m in masons
        ):
            continue
        chosen.append(case)
    return chosen


def cases_by_name(names: list[str]) -> list[PaperCase]:
    """The paper cases called ``names`` (PaperCase.name), in that order; ValueError for unknown names."""
    known = {c.name: c for c in paper_cases()}
    unknown = [name for name in names if name not in known]
    if unknown:
        raise ValueError(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(known)}")
    return [known[name] for name in names]


def _run_case(config_json: str, path: str) -> tuple[str, float]:
    from ersim.simulation import run_simulation

    config = SimulationConfig.model_validate_json(config_json)
    start = time.perf_counter()
    run_simulation(config, path, resume=True)
    return path, time.perf_counter() - start


def check_reusable(path: Path, config: SimulationConfig) -> None:
    """ValueError unless ``path`` is absent or holds a run of ``config`` (which it then resumes or reuses)."""
    if path.exists():
        from ersim.io import read_config

        if SimulationConfig.model_validate(read_config(path)).canonical_json() != config.canonical_json():
            raise ValueError(f"{path} holds a run of a different config; choose another --outdir or remove it")


def case_path(outdir: Path, case: PaperCase, seed: int, seeds: list[int]) -> Path:
    """Results file of ``case`` for ``seed`` of the ensemble ``seeds``: OUTDIR/<case>.h5 for the first seed
    (so a one-seed sweep is reused by a later ensemble that starts with its seed), OUTDIR/<case>_seed<k>.h5
    for the others."""
    return outdir / (f"{case.name}.h5" if seed == seeds[0] else f"{case.name}_seed{seed}.h5")


def case_paths(outdir: Path, case: PaperCase, seeds: list[int]) -> list[Path]:
    """The results files of ``case``, one per seed in the order of ``seeds`` (:func:`case_path`)."""
    return [case_path(outdir, case, seed, seeds) for seed in seeds]


def run_cases(cases, outdir: Path, duration, seeds: list[int], output_interval, processes) -> dict[str, float]:
    """Run every case for every seed (in parallel processes); returns wall seconds per results-file stem."""
    outdir.mkdir(parents=True, exist_ok=True)
    runs = [(case, seed, path) for case in cases for seed, path in zip(seeds, case_paths(outdir, case, seeds))]
    for case, seed, path in runs:
        check_reusable(path, case.config(duration, seed, output_interval))
    walls: dict[str, float] = {}
    with ProcessPoolExecutor(max_workers=processes) as pool:
        jobs = {
            pool.submit(_run_case, case.config(duration, seed, output_interval).model_dump_json(), str(path)): path
            for case, seed, path in runs
        }
        for future in as_completed(jobs):
            path = jobs[future]
            _, wall = future.result()
            walls[path.stem] = wall
            print(f"  finished {path.stem} in {wall:.0f} s", file=sys.stderr)
    return walls


def ensemble_averages(paths: list[Path], transient: float | None) -> dict[str, dict]:
    """Time averages of one case over runs from different seeds: {name: {"mean", "ci95", "runs", "per_run"}}.

    Each run is averaged over t >= transient (None: min(1, 0.1 T)). One run: its block-averaging 95%
    half-width (ersim.rheology.averages). Several runs: the mean of the run averages with the Student-t
    half-width t_{0.975, n-1} s / sqrt(n) of their scatter, which also covers what a single run's block
    average cannot see (e.g. which strain-periodic state a run settles into). ``per_run`` lists the run
    averages in the order of ``paths``. Names missing from a run are left out.
    """
    from ersim.io import rheology_summary

    per_run = [rheology_summary(path, transient)["values"] for path in paths]
    out = {}
    for name in set.intersection(*(set(values) for values in per_run)):
        means = np.array([values[name]["mean"] for values in per_run])
        if means.size == 1:
            ci = per_run[0][name]["ci95"]
        else:
            ci = float(stdtrit(means.size - 1, 0.975) * means.std(ddof=1) / math.sqrt(means.size))
        out[name] = {
            "mean": float(means.mean()),
            "ci95": ci,
            "runs": int(means.size),
            "per_run": [float(m) for m in means],
        }
    return out


def format_mean_ci(mean: float | None, ci: float | None) -> str:
    """``mean +- ci`` as the tables print it ("-" without a mean, the mean alone without a ci)."""
    if mean is None:
        return "-"
    return f"{mean:.4g}" + (f" +- {ci:.2g}" if ci is not None else "")


def comparison_rows(cases, averages: dict[str, dict], names) -> list[dict]:
    """One row per case and name: our average ``averages[case.name]`` (ensemble_averages) beside the paper's."""
    rows = []
    for case in cases:
        summary = averages[case.name]
        for name in names:
            ours = summary.get(name)
            theirs = case.paper.get(name)
            if theirs is None:
                continue
            rows.append(
                {
                    "case": case.name,
                    "mason": case.mason,
                    "near_field": case.near_field,
                    "name": name,
                    "ours": None if ours is None else ours["mean"],
                    "ours_ci": None if ours is None else ours["ci95"],
                    "paper": theirs[0],
                    "paper_ci": theirs[1],
                }
            )
    return rows


def print_table(rows, stream=sys.stdout) -> None:
    header = f"{'case':28s} {'name':7s} {'ours':>20s} {'paper':>20s} {'ratio':>7s}"
    print(header, file=stream)
    print("-" * len(header), file=stream)
    for r in rows:
        ratio = "-" if not r["ours"] or not r["paper"] else f"{r['ours'] / r['paper']:.2f}"
        print(
            f"{r['case']:28s} {r['name']:7s} {format_mean_ci(r['ours'], r['ours_ci']):>20s} "
            f"{format_mean_ci(r['paper'], r['paper_ci']):>20s} {ratio:>7s}",
            file=stream,
        )


def print_per_seed(cases, averages: dict[str, dict], names, seeds, stream=sys.stdout) -> None:
    """Each seed's time average (``ensemble_averages``' per_run) beside the paper's mean, one row per case
    and name: the spread behind the Student-t interval of the table."""
    header = f"{'case':28s} {'name':7s} " + " ".join(f"{f'seed {s}':>9s}" for s in seeds) + f" {'paper':>9s}"
    print(header, file=stream)
    print("-" * len(header), file=stream)
    for case in cases:
        for name in names:
            ours = averages[case.name].get(name)
            if ours is None:
                continue
            paper = case.paper.get(name, (None, None))[0]
            cells = " ".join(f"{v:9.4g}" for v in ours["per_run"])
            print(f"{case.name:28s} {name:7s} {cells} {'-' if paper is None else f'{paper:.4g}':>9s}", file=stream)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="ersim reproduce", description=__doc__.split("\n")[0])
    parser.add_argument("target", choices=["table2", "table4", "fig4", "convergence"])
    parser.add_argument("--outdir", default="reproduce-out", help="results files and plots")
    parser.add_argument("--duration", type=float, default=None, help="simulated time per case (default: paper's T)")
    parser.add_argument("--mason", default=None, help="comma-separated Mason numbers to run (default: all)")
    parser.add_argument("--near-field", choices=["both", "yes", "no"], default="both")
    parser.add_argument("--large", action="store_true", help="also the N = 49 and 2:1-box N = 50 rows")
    parser.add_argument(
        "--cases", default=None, help="comma-separated case names (e.g. n50_rect_2x1_ff_ma1e-4), instead of the filters"
    )
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--seeds",
        default=None,
        help="comma-separated seeds (default: --seed); tables average each case over them, "
        "convergence takes the first as baseline and the others as variants",
    )
    parser.add_argument(
        "--transient",
        type=float,
        default=None,
        help="average over t >= this [1/gamma_dot] (default: min(1, 0.1 T)); the paper reports "
        "steady values after ~7 at Ma = inf and ~3-4 at small Ma",
    )
    parser.add_argument("--output-interval", type=float, default=0.01)
    parser.add_argument("--no-plots", action="store_true")
    study = parser.add_argument_group("convergence (one --mason; --near-field yes or no; first values = baseline)")
    study.add_argument("--tolerances", default="2e-4", help="step-error tolerances [a]")
    study.add_argument("--contact-gaps", default=f"{DEFAULT_CONTACT_GAP:g}", help="contact floors [a]")
    study.add_argument(
        "--fixed-steps", default=None, help="explicit Euler variants with these fixed steps (the paper's integration)"
    )
    study.add_argument("--durations", default=None, help="simulated times (default: the paper's T)")
    study.add_argument("--sizes", default="25", help="numbers of spheres")
    args = parser.parse_args(argv)
    outdir = Path(args.outdir)
    if args.target == "fig4":
        from ersim.reproduce_plots import reproduce_fig4

        reproduce_fig4(outdir, seed=args.seed)
        return 0
    if args.target == "convergence":
        return _convergence(args, outdir)
    try:
        masons = None if args.mason is None else _number_list(args.mason, float, "--mason")
        seeds = _seeds(args)
        if args.processes < 1:
            raise ValueError("--processes must be >= 1")
        cases = select_cases(args.large, args.near_field, masons)
        if args.cases is not None:
            cases = cases_by_name(args.cases.split(","))
        if args.target == "table4":
            cases = [c for c in cases if "chi_T" in c.paper]
        if not cases:
            raise ValueError("no paper case matches the options")
        _check_transient(args.transient, [args.duration or case.duration for case in cases])
        walls = run_cases(cases, outdir, args.duration, seeds, args.output_interval, args.processes)
    except ValueError as exc:
        print(f"ersim reproduce: {exc}", file=sys.stderr)
        return 2
    names = VISCOSITIES if args.target == "table2" else NORMAL_STRESSES
    paths = {case.name: case_paths(outdir, case, seeds) for case in cases}
    averages = {case.name: ensemble_averages(paths[case.name], args.transient) for case in cases}
    rows = comparison_rows(cases, averages, names)
    window = "min(1, 0.1 T)" if args.transient is None else f"{args.transient:g}"
    spread = (
        f"mean of seeds {','.join(map(str, seeds))} +- Student-t 95% half-width of their scatter"
        if len(seeds) > 1
        else f"seed {seeds[0]}, +- 95% block-averaging half-width"
    )
    print(f"averages over t >= {window}; {spread}")
    print_table(rows)
    if len(seeds) > 1:
        print("\nper-seed time averages")
        print_per_seed(cases, averages, names, seeds)
    print("\nwall time per run [s]: " + ", ".join(f"{k} {v:.0f}" for k, v in sorted(walls.items())))
    if not args.no_plots:
        from ersim.reproduce_plots import plot_flow_curves, plot_time_traces

        written = plot_flow_curves(cases, averages, outdir) + plot_time_traces(
            cases, [paths[case.name][0] for case in cases]
        )
        print("plots: " + ", ".join(str(p) for p in written))
    return 0


def _seeds(args) -> list[int]:
    """``--seeds`` as a list of distinct seeds in the config's range [0, 2^63), or [``--seed``]; ValueError
    otherwise."""
    seeds = _number_list(args.seeds, int, "--seeds", minimum=0) if args.seeds else [args.seed]
    if any(not 0 <= seed < 2**63 for seed in seeds):
        option = "--seeds" if args.seeds else "--seed"
        raise ValueError(f"{option} must lie in [0, 2^63), got {args.seeds or args.seed!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds must not repeat a seed, got {args.seeds!r}")
    return seeds


def _check_transient(transient: float | None, durations: list[float]) -> None:
    """ValueError unless the averaging start lies in [0, T) of every run."""
    if transient is None:
        return
    if not (math.isfinite(transient) and 0.0 <= transient < min(durations)):
        raise ValueError(
            f"--transient must lie in [0, T) of every case (shortest T = {min(durations):g}), got {transient:g}"
        )


def _number_list(text: str, kind, option: str, minimum=None) -> list:
    """Comma-separated values of ``kind``, each positive (or >= ``minimum`` when given); ValueError otherwise."""
    try:
        values = [kind(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"{option} must be comma-separated {kind.__name__} values, got {text!r}") from None
    if any(not (v > 0 if minimum is None else v >= minimum) for v in values):
        bound = "positive" if minimum is None else f">= {minimum}"
        raise ValueError(f"{option} values must be {bound}, got {text!r}")
    return values


def _convergence(args, outdir: Path) -> int:
    from ersim.convergence import print_study, run_study, study_rows, study_variants

    try:
        if args.mason is None or "," in args.mason:
            raise ValueError("convergence needs exactly one --mason value")
        mason = float(args.mason)
        if args.near_field == "both":
            raise ValueError("convergence needs --near-field yes or no")
        near_field = args.near_field == "yes"
        matches = select_cases(False, args.near_field, [mason])
        case = matches[0] if matches else PaperCase(25, "square", near_field, mason, 10.0, {})
        seeds = _seeds(args)
        durations = _number_list(args.durations, float, "--durations") if args.durations else [case.duration]
        sizes = _number_list(args.sizes, int, "--sizes")
        _check_transient(args.transient, durations)
        base = case.config(durations[0], seeds[0], args.output_interval)
        variants = study_variants(
            base,
            seeds=seeds,
            tolerances=_number_list(args.tolerances, float, "--tolerances"),
            contact_gaps=_number_list(args.contact_gaps, float, "--contact-gaps"),
            durations=durations,
            sizes=sizes,
            fixed_steps=_number_list(args.fixed_steps, float, "--fixed-steps") if args.fixed_steps else [],
        )
    except ValueError as exc:
        print(f"ersim reproduce: {exc}", file=sys.stderr)
        return 2
    try:
        walls = run_study(variants, outdir, args.processes)
    except ValueError as exc:
        print(f"ersim reproduce: {exc}", file=sys.stderr)
        return 2
    print(
        f"N = {variants[0].config.n_particles} (baseline), Ma = {args.mason}, near field {'yes' if near_field else 'no'}; "
        f"wall s: this invocation (0: file reused)"
    )
    print_study(study_rows(variants, outdir, walls, args.transient), case.paper or None, mason)
    return 0
