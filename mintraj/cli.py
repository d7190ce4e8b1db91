"""`mintraj`: one entry point, one sub-command per job, each a thin shell over a library call.

Every package contributes its sub-commands through ``register(subparsers)`` in its own
``cli.py``; a handler returns the exit code. Errors that users cause (bad files, bad
connection strings, vehicles that refuse) are exceptions with an ``exit_code``
attribute: they end in one line on stderr and that code, never a traceback.

Exit codes: 0 success, 1 a flight that aborted to hold (or tracked worse than asked),
2 bad input or a refusal, 3 a solve that did not converge, 4 a plan whose validation
verdict is invalid (planner/verdict.py; flown or written only with --accept-invalid),
130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from pathlib import Path

import mavio  # noqa: F401  (MAVLINK20 before anything imports pymavlink)

# Sub-command providers, in the order of the data flow.
PROVIDERS = ("planner.cli", "sitl.cli", "gcs.cli", "logs.cli", "mintraj.flight_test",
             "campaign.cli")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mintraj",
        description="Minimum-time UAV trajectories: plan, validate, fly in SITL or on a "
                    "vehicle over MAVLink, log to MCAP, replay against the plan.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in PROVIDERS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as err:
            if err.name == name:
                continue  # that package has no command line yet
            raise
        module.register(sub)
    demo = sub.add_parser(
        "demo", help="the main job on the embedded defaults (what `make demo` runs)")
    demo.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    demo.set_defaults(handler=_demo)
    bench = sub.add_parser("bench", help="run the benchmarks and rewrite BENCHMARKS.md")
    bench.add_argument("names", nargs="*", help="benchmark modules to run (default: all)")
    bench.set_defaults(handler=_bench)
    return parser


def _demo(args: argparse.Namespace) -> int:
    parser = build_parser()
    if "flight-test" in _commands(parser):
        return _dispatch(parser, ["flight-test", "--out", args.out])
    return _dispatch(parser, ["plan", "--example", "paper-2", "--out",
                              str(Path(args.out) / "plan.json")])


def _bench(args: argparse.Namespace) -> int:
    root = Path(__file__).resolve().parent.parent
    if not (root / "bench" / "run.py").exists():
        print("mintraj bench: needs a source checkout (bench/ beside the packages); "
              "run it from the repository with `make bench`", file=sys.stderr)
        return 2
    sys.path.insert(0, str(root))
    run = importlib.import_module("bench.run")
    return int(run.main(list(args.names)))


def _commands(parser: argparse.ArgumentParser) -> set[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return set(action.choices)
    return set()


def _dispatch(parser: argparse.ArgumentParser, argv: Sequence[str]) -> int:
    args = parser.parse_args(list(argv))
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print(f"mintraj {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # user-facing errors carry their exit code
        code = getattr(err, "exit_code", None)
        if code is None:
            raise
        print(f"mintraj {args.command}: {err}", file=sys.stderr)
        return int(code)


def main(argv: Sequence[str] | None = None) -> int:
    return _dispatch(build_parser(), sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
