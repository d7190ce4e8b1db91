"""Run a campaign on Dask: an embedded LocalCluster by default, or an existing cluster.

The task graph: one solve per plan still needed, one flight per run still needed, each
flight depending on its plan's solve, so a flight starts as soon as its plan is ready
(no phases). Workers are processes with one thread each: a CasADi solve holds the GIL
and its objects do not pickle, so each task builds its own, in a child process
(campaign/tasks.py). Results come back to this client and are written here as they
finish (campaign/results.py); a rerun skips what exists.

A worker that dies (SIGKILL, a lost machine) has its tasks rescheduled by Dask on the
others (``distributed.scheduler.allowed-failures``, 3 by default); a retried task returns
one outcome like any other, kept by run_id, so nothing is lost or counted twice. Ctrl-C
sets the campaign's stop event (every task kills its child), cancels what is left and
closes the cluster; what finished is on disk and a rerun goes on from there.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campaign.config import Campaign, PlanSpec, RunSpec
from campaign.results import ResultStore
from campaign.tasks import fly_task, solve_task

Say = Callable[[str], None]
PROGRESS_PERIOD_S = 2.0


class EngineError(RuntimeError):
    """No cluster to run on (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class CampaignReport:
    """This invocation's counts (``ok``, ``failed``: the runs it flew; ``skipped``: found
    done) and the table's (``failed_in_table``: the campaign's runs recorded as failed)."""

    out: Path
    total: int
    skipped: int
    ok: int
    failed: int
    wall_s: float
    workers: int
    failed_in_table: int = 0

    @property
    def complete(self) -> bool:
        return self.ok + self.failed + self.skipped == self.total


@contextlib.contextmanager
def cluster_client(scheduler: str | None, workers: int | None, say: Say) -> Iterator[Any]:
    """A distributed.Client: on ``scheduler`` (tcp://HOST:PORT), or on a LocalCluster of
    ``workers`` processes (default: the machine's cores), one thread each."""
    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.worker.daemon": False,
                          "distributed.scheduler.worker-ttl": "5 minutes"}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, TimeoutError) as err:
                raise EngineError(f"no Dask scheduler at {scheduler}: {err}") from None
            try:
                yield client
            finally:
                client.close(timeout=5)
            return
        n = workers or os.cpu_count() or 1
        dashboard = ":0" if importlib.util.find_spec("bokeh") is not None else None
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=dashboard, host="127.0.0.1")
        client = Client(cluster)
        try:
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)


def _dashboard(client: Any) -> str:
    if importlib.util.find_spec("bokeh") is None:
        return "Dask's dashboard needs bokeh (pip install bokeh)"
    return f"Dask dashboard: {client.dashboard_link}"


def run_campaign(campaign: Campaign, out: Path, scheduler: str | None = None,
                 workers: int | None = None, rerun_failed: bool = False,
                 say: Say | None = None) -> CampaignReport:
    """Solve and fly what the output folder does not hold yet; write as runs finish."""
    tell = say or (lambda text: None)
    started = time.monotonic()
    store = ResultStore(out)
    todo = [r for r in campaign.runs if not store.finished(r.run_id, rerun_failed)]
    skipped = len(campaign.runs) - len(todo)
    if skipped:
        tell(f"campaign {campaign.name}: {skipped} of {len(campaign.runs)} runs already in "
             f"{out}, skipped{'' if rerun_failed else ' (failed ones too: --rerun-failed)'}")
    if not todo:
        return CampaignReport(out, len(campaign.runs), skipped, 0, 0, 0.0, 0,
                              _failed_in_table(campaign, store))
    with cluster_client(scheduler, workers, tell) as client:
        n_workers = len(client.scheduler_info(n_workers=-1).get("workers", {}))
        where = f"scheduler {scheduler}" if scheduler else "an embedded LocalCluster"
        n_plans = len({r.plan.plan_id for r in todo})
        tell(f"campaign {campaign.name}: {len(todo)} runs of {n_plans} plans on {n_workers} "
             f"workers ({where}); {_dashboard(client)}")
        ok, failed = _drive(client, campaign, todo, store, tell, started)
    return CampaignReport(out, len(campaign.runs), skipped, ok, failed,
                          time.monotonic() - started, n_workers,
                          _failed_in_table(campaign, store))


def _failed_in_table(campaign: Campaign, store: ResultStore) -> int:
    return sum(1 for r in campaign.runs
               if r.run_id in store.rows and store.rows[r.run_id]["status"] != "ok")


def solve_plans(campaign: Campaign, plans: list[PlanSpec], scheduler: str | None,
                workers: int | None, keep: Callable[[PlanSpec, dict[str, Any]], None],
                say: Say) -> None:
    """Solve ``plans`` on the cluster; ``keep(spec, outcome)`` as each one finishes."""
    from distributed import Event, as_completed

    with cluster_client(scheduler, workers, say) as client:
        token = uuid.uuid4().hex[:8]
        stop_name = f"mintraj-stop-{token}"
        stop = Event(stop_name, client=client)
        stop.clear()
        say(f"library: solving {len(plans)} plans; {_dashboard(client)}")
        futures = {client.submit(solve_task, p.to_dict(), campaign.plan_timeout_s, stop_name,
                                 key=f"plan-{p.name}-{p.plan_id}-{token}", pure=False): p
                   for p in plans}
        try:
            for fut in as_completed(futures):
                keep(futures[fut], _outcome(fut, {"status": "failed: the solve task failed"}))
        except BaseException:
            with contextlib.suppress(Exception):
                stop.set()
            with contextlib.suppress(Exception):
                client.cancel(list(futures), force=True)
            raise


def _drive(client: Any, campaign: Campaign, todo: list[RunSpec], store: ResultStore,
           tell: Say, started: float) -> tuple[int, int]:
    from distributed import Event, as_completed

    token = uuid.uuid4().hex[:8]
    stop_name = f"mintraj-stop-{token}"
    stop = Event(stop_name, client=client)
    stop.clear()
    plans: dict[str, Any] = {}  # plan_id -> a future, or an earlier outcome
    for run in todo:
        pid = run.plan.plan_id
        if pid in plans:
            continue
        earlier = store.solved_plan(pid)
        plans[pid] = earlier if earlier is not None else client.submit(
            solve_task, run.plan.to_dict(), campaign.plan_timeout_s, stop_name,
            key=f"plan-{run.plan.name}-{pid}-{token}", pure=False)
    runs: dict[Any, RunSpec] = {}
    for run in todo:
        fut = client.submit(fly_task, {**run.to_dict(), "plots": campaign.plots},
                            plans[run.plan.plan_id], campaign.run_timeout_s, stop_name,
                            key=f"run-{run.run_id}-{token}", pure=False)
        runs[fut] = run
    plan_futures = {f: pid for pid, f in plans.items() if not isinstance(f, dict)}
    solved: dict[str, dict[str, Any]] = {pid: o for pid, o in plans.items()
                                         if isinstance(o, dict)}
    progress = _Progress(len(todo), tell, client, started)
    ok = failed = 0
    try:
        for fut in as_completed([*plan_futures, *runs]):
            if fut in plan_futures:
                pid = plan_futures[fut]
                outcome = _outcome(fut, {"status": "failed: the solve task failed"})
                solved[pid] = outcome
                store.put_plan(pid, outcome)
                if outcome.get("status") != "ok":
                    progress.note(f"plan {pid}: {outcome.get('status')}")
                continue
            run = runs[fut]
            outcome = _outcome(fut, {"status": "failed: the flight task failed"})
            pid = run.plan.plan_id
            if pid not in solved:  # its plan finished in the same batch, not yielded yet
                solved[pid] = _outcome(plans[pid], {"status": "failed: the solve task failed"})
            row = store.put_run(run, outcome, solved[pid])
            if row["status"] == "ok":
                ok += 1
            else:
                failed += 1
                progress.note(f"run {run.run_id} ({run.plan.name}, seed {run.flight.seed}, "
                              f"gust {run.flight.gust_m_s:g}): {row['status']}")
            progress.done(row["status"] == "ok")
    except BaseException:
        with contextlib.suppress(Exception):
            stop.set()
        with contextlib.suppress(Exception):
            client.cancel([*plan_futures, *runs], force=True)
        raise
    finally:
        progress.close()
    return ok, failed


def _outcome(fut: Any, default: dict[str, Any]) -> dict[str, Any]:
    """A finished future's outcome; a task that raised (a worker lost too often:
    KilledWorker) is an outcome that says so."""
    try:
        result = fut.result()
    except Exception as err:
        return {**default, "status": f"failed: {type(err).__name__}: {err}"[:500]}
    return result if isinstance(result, dict) else default


class _Progress:
    """One line every PROGRESS_PERIOD_S: done, failed, running, ETA."""

    def __init__(self, total: int, say: Say, client: Any, started: float) -> None:
        self.total, self.say, self.client, self.started = total, say, client, started
        self.ok = self.failed = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="campaign-progress",
                                        daemon=True)
        self._thread.start()

    def done(self, ok: bool) -> None:
        with self._lock:
            if ok:
                self.ok += 1
            else:
                self.failed += 1

    def note(self, text: str) -> None:
        self.say(f"  {text}")

    def line(self) -> str:
        with self._lock:
            finished = self.ok + self.failed
            ok, failed = self.ok, self.failed
        try:  # with one thread per worker, at most one task per worker executes
            processing = self.client.processing()
            running = sum(min(1, sum(1 for k in keys if str(k).startswith("run-")))
                          for keys in processing.values())
        except Exception:
            running = 0
        elapsed = time.monotonic() - self.started
        left = self.total - finished
        eta = "?" if finished == 0 else _duration(elapsed / finished * left)
        return (f"  {finished}/{self.total} runs done ({ok} ok, {failed} failed), "
                f"{running} flying, ETA {eta}, {_duration(elapsed)} so far")

    def _run(self) -> None:
        while not self._stop.wait(PROGRESS_PERIOD_S):
            text = self.line()
            if sys.stderr.isatty():
                print("\r" + text, end="", file=sys.stderr, flush=True)
            else:
                self.say(text)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        if sys.stderr.isatty():
            print(file=sys.stderr)
        self.say(self.line())


def _duration(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"
