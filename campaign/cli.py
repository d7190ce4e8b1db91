"""`mintraj campaign` and `mintraj library`: thin shells over campaign/engine.py and
campaign/library.py."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "campaign", help="solve and fly a campaign file's plans x flights on Dask",
        description="Solves every plan of CAMPAIGN.toml once and flies each in every "
                    "flight condition, in lockstep, on an embedded Dask LocalCluster or "
                    "an existing cluster; results.parquet, summary.md and a folder per "
                    "run under --out. Rerunning skips what is there (docs/campaigns.md).")
    p.add_argument("campaign", type=Path, help="the campaign file (TOML)")
    p.add_argument("--out", type=Path, required=True, help="output folder (runs/NAME)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="an existing Dask scheduler (default: an embedded LocalCluster)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="embedded cluster: worker processes (default: the machine's cores)")
    p.add_argument("--rerun-failed", action="store_true",
                   help="run again the runs recorded as failed (ok ones are kept)")
    p.set_defaults(handler=_campaign)
    from campaign.library import register as register_library

    register_library(sub)


def _campaign(args: argparse.Namespace) -> int:
    from campaign.config import CampaignError, load_campaign
    from campaign.engine import run_campaign
    from campaign.summary import write_summary

    if args.workers is not None and args.workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise CampaignError("--workers is for the embedded cluster; an existing "
                            "cluster (--scheduler) has its own")
    if args.scheduler is not None and not args.scheduler.startswith(("tcp://", "tls://")):
        raise CampaignError(f"--scheduler: expected tcp://HOST:PORT, got {args.scheduler!r}")
    campaign = load_campaign(args.campaign)
    report = run_campaign(campaign, args.out, scheduler=args.scheduler,
                          workers=args.workers, rerun_failed=args.rerun_failed, say=_say)
    summary = write_summary(args.out, campaign.name)
    print(f"campaign {campaign.name}: {report.ok} ok, {report.failed} failed, "
          f"{report.skipped} already there, of {report.total} runs in "
          f"{report.wall_s:.1f} s; {args.out / 'results.parquet'}, {summary}")
    if report.failed_in_table:
        print(f"campaign {campaign.name}: {report.failed_in_table} runs failed (summary.md "
              "says why; --rerun-failed runs them again)", file=sys.stderr)
    return 0 if report.failed_in_table == 0 else 1
