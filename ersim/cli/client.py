"""``ersim-client``: submit, sweep, poll, wait for and fetch jobs of an ersim server from scripts.

Answers are printed as JSON on stdout; progress while waiting goes to stderr. Exit codes: 0 success
(``wait``: the job completed), 1 the job failed or was cancelled, 2 usage error, 3 the server refused.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import httpx

from ersim.client import ErsimClient, ErsimError, Job


def _load_config(name: str) -> dict[str, Any]:
    text = sys.stdin.read() if name == "-" else Path(name).read_text()
    config = json.loads(text)
    if not isinstance(config, dict):
        raise ValueError(f"{name} must hold a JSON object (a simulation config)")
    return config


def _masons(text: str) -> list[float | str]:
    values: list[float | str] = []
    for item in text.split(","):
        item = item.strip()
        values.append("inf" if item.lower() == "inf" else float(item))
    return values


def _print(value: Any) -> None:
    print(json.dumps(value, indent=2))


def _progress_printer():
    """A progress callback writing one line per change to stderr (rewritten in place on a terminal)."""
    last = {}

    def report(job: Job) -> None:
        progress, stream = job["progress"], sys.stderr
        line = f"job {job['id']}: {job['status']:<9} {100 * progress['fraction']:5.1f}%"
        if progress["time"] is not None:
            line += f"  t = {progress['time']:g}"
        if job.get("attempts", 0) > 1:
            line += f"  (attempt {job['attempts']})"
        if last.get(job["id"]) == line:
            return
        last[job["id"]] = line
        end = "\r" if stream.isatty() and job["status"] not in ("completed", "failed", "cancelled") else "\n"
        print(line, end=end, file=stream, flush=True)

    return report


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ersim-client", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--url",
        default=os.environ.get("ERSIM_URL", "http://127.0.0.1:8000"),
        help="server address (default $ERSIM_URL or http://127.0.0.1:8000)",
    )
    parser.add_argument("--api-key", default=os.environ.get("ERSIM_API_KEY"), help="default $ERSIM_API_KEY")
    sub = parser.add_subparsers(dest="command", required=True)

    submit = sub.add_parser("submit", help="queue a job from a config JSON file ('-': stdin)")
    submit.add_argument("config")
    submit.add_argument("--priority", type=int, default=0)
    submit.add_argument("--name")
    submit.add_argument("--idempotency-key")
    submit.add_argument("--wait", action="store_true", help="wait for the job and print it at the end")

    sweep = sub.add_parser("sweep", help="queue one job per Mason number")
    sweep.add_argument("--mason", required=True, type=_masons, help="comma-separated, e.g. 1e-1,1e-2,inf")
    sweep.add_argument("--base", help="base config JSON file (default: all defaults)")
    sweep.add_argument("--near-field", choices=("on", "off", "both"), help="default: the base config's value")
    sweep.add_argument("--priority", type=int, default=0)
    sweep.add_argument("--name")
    sweep.add_argument("--wait", action="store_true", help="wait for every job, then print the flow curve")

    for name, text in (("status", "print a job"), ("cancel", "cancel a job")):
        sub.add_parser(name, help=text).add_argument("id", type=int)
    wait = sub.add_parser("wait", help="wait until a job has finished, showing progress")
    wait.add_argument("id", type=int)
    wait.add_argument("--interval", type=float, default=2.0, help="seconds between polls")
    wait.add_argument("--timeout", type=float, help="give up after this many seconds")
    fetch = sub.add_parser("fetch", help="download a job's HDF5 file")
    fetch.add_argument("id", type=int)
    fetch.add_argument("-o", "--output", required=True, type=Path)
    rheology = sub.add_parser("rheology", help="print a job's rheology summary")
    rheology.add_argument("id", type=int)
    rheology.add_argument("--transient", type=float, help="simulated time to skip")
    structure = sub.add_parser("structure", help="print a job's near-contact microstructure averages")
    structure.add_argument("id", type=int)
    structure.add_argument("--transient", type=float, help="simulated time to skip")
    structure.add_argument("--contact-gap", type=float, help="near-contact surface gap [a] (server default 0.1)")
    listing = sub.add_parser("list", help="list jobs, newest first")
    listing.add_argument("--status", action="append", help="repeat for several")
    listing.add_argument("--limit", type=int, default=50)
    sub.add_parser("health", help="print /healthz")
    return parser


def _wait_all(client: ErsimClient, job_ids: list[int], interval: float, timeout: float | None) -> list[Job]:
    report = _progress_printer()
    return [client.wait(job_id, poll_interval=interval, timeout=timeout, on_progress=report) for job_id in job_ids]


def run(args: argparse.Namespace, client: ErsimClient) -> int:
    if args.command == "submit":
        job = client.submit(
            _load_config(args.config), priority=args.priority, name=args.name, idempotency_key=args.idempotency_key
        )
        if args.wait:
            job = _wait_all(client, [job["id"]], 2.0, None)[0]
        _print(job)
        return 0 if not args.wait or job["status"] == "completed" else 1
    if args.command == "sweep":
        base = _load_config(args.base) if args.base else {}
        near_field = {"on": True, "off": False, "both": "both", None: None}[args.near_field]
        sweep = client.create_sweep(base, args.mason, near_field=near_field, priority=args.priority, name=args.name)
        if args.wait:
            jobs = _wait_all(client, [job["id"] for job in sweep["jobs"]], 2.0, None)
            sweep = client.sweep(sweep["id"])
            _print(sweep["flow_curve"])
            return 0 if all(job["status"] == "completed" for job in jobs) else 1
        _print(sweep)
        return 0
    if args.command == "status":
        _print(client.job(args.id))
        return 0
    if args.command == "cancel":
        _print(client.cancel(args.id))
        return 0
    if args.command == "wait":
        job = _wait_all(client, [args.id], args.interval, args.timeout)[0]
        _print(job)
        return 0 if job["status"] == "completed" else 1
    if args.command == "fetch":
        path = client.download(args.id, args.output)
        print(f"wrote {path} ({path.stat().st_size} bytes)", file=sys.stderr)
        return 0
    if args.command == "rheology":
        _print(client.rheology(args.id, transient=args.transient))
        return 0
    if args.command == "structure":
        _print(client.structure(args.id, transient=args.transient, contact_gap=args.contact_gap))
        return 0
    if args.command == "list":
        _print(client.list_jobs(args.status, limit=args.limit))
        return 0
    _print(client.health())
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with ErsimClient(args.url, api_key=args.api_key) as client:
            return run(args, client)
    except ErsimError as exc:
        print(f"ersim-client: {exc}", file=sys.stderr)
        return 3
    except httpx.HTTPError as exc:
        print(f"ersim-client: cannot reach {args.url}: {exc}", file=sys.stderr)
        return 3
    except TimeoutError as exc:  # before OSError, of which it is a subclass
        print(f"ersim-client: {exc}", file=sys.stderr)
        return 1
    except (OSError, ValueError) as exc:
        print(f"ersim-client: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
