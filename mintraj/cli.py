"""`mintraj`: one entry point, one sub-command per job, each a thin shell over a library call.

Every package contributes its sub-commands through ``register(subparsers)`` in its own
``cli.py``; a handler returns the exit code. Errors that users cause (bad files, bad
connection strings, vehicles that refuse) are exceptions with an ``exit_code``
attribute: they end in one line on stderr and that code, never a traceback.

The benchmarks are no sub-command: bench/ is not part of the distribution; ``make bench``
(or ``python -m bench.run [NAME ...]`` in a checkout) runs them.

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
        importlib.import_module(name).register(sub)
    demo = sub.add_parser(
        "demo", help="the main job on the embedded defaults (what `make demo` runs)")
    demo.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    demo.set_defaults(handler=_demo)
    return parser


def _demo(args: argparse.Namespace) -> int:
    return _dispatch(build_parser(), ["flight-test", "--out", args.out])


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
