"""Host watch: did the machine itself hold up a real-time test?

The real-time tests fly a SITL over UDP against the wall clock, often faster than real
time (--speed 3 turns 20 ms of wall time into 60 ms of vehicle time). On a virtual
machine whose host takes the CPU away (the steal column of /proc/stat), every process
stops at once and a flight that is right misses a wall-clock limit: clean-clone runs of
2026-12-16 failed on a 50 Hz rate read as 49.25 Hz, a one-way delay of 52.9 ms against
50 and a tracking RMS of 0.174 m against 0.10, all on hosts stealing 10-20 % of the CPU,
none reproducible on a quiet one.

``HostWatch`` measures that, independently of the test: a separate process sleeps 2 ms
at a time and records how late the kernel wakes it, and the steal counter is read before
and after. ``disturbed`` is the verdict the suite uses to allow a real-time test that
failed another attempt (tests/conftest.py); a test that fails on an undisturbed host
fails at once, and one that fails on every attempt fails.

Run as ``python -m tests.hostwatch``: it watches until its stdin closes; each line it
reads ("mark" or "report") it answers with one JSON line of what it saw since the last
mark.
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

PERIOD_S = 0.002
# A wake-up this late is not the scheduler's granularity (the worst seen beside a solve
# on the other core, on 2026-12-16's host: 6-8 ms in 60 s) but the whole machine stopped.
STALL_S = 0.012
# Of both cores' time, the share the hypervisor took: 2-6 % is this host's usual,
# 18 % was measured over a clean-clone run with two real-time failures.
STEAL_SHARE = 0.08
ANSWER_TIMEOUT_S = 5.0  # the watcher answers within a millisecond when alive
CLOCK_TICK_HZ = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def steal_s() -> float:
    """CPU seconds (all cores) the hypervisor has taken since boot; 0.0 where unknown."""
    try:
        with open("/proc/stat") as f:
            fields = f.readline().split()
        return int(fields[8]) / CLOCK_TICK_HZ
    except (OSError, IndexError, ValueError):
        return 0.0


@dataclass(frozen=True)
class HostReport:
    wall_s: float
    wakeups: int
    worst_late_s: float
    stalls: int  # wake-ups later than STALL_S
    steal_s: float
    cores: int

    @property
    def steal_share(self) -> float:
        # over at least a second: the counter moves in 10 ms ticks
        return self.steal_s / (max(self.wall_s, 1.0) * self.cores)

    @property
    def disturbed(self) -> bool:
        return self.worst_late_s > STALL_S or self.steal_share > STEAL_SHARE

    def describe(self) -> str:
        verdict = "disturbed" if self.disturbed else "quiet"
        return (f"host {verdict}: worst wake-up {self.worst_late_s * 1e3:.1f} ms late "
                f"({self.stalls} over {STALL_S * 1e3:.0f} ms in {self.wakeups}), "
                f"steal {self.steal_s:.2f} s = {self.steal_share:.1%} of {self.cores} cores "
                f"over {self.wall_s:.1f} s")


class HostWatch:
    """A watcher process for the session; ``mark()`` starts a window, ``report()`` ends it.

    One process serves every test: a new one per test would watch nothing for the first
    ~0.1 s of each, while the interpreter starts.
    """

    def __init__(self) -> None:
        self._proc: subprocess.Popen[str] | None = None
        self._steal0 = 0.0
        self._wall0 = 0.0

    def start(self) -> HostWatch:
        self._proc = subprocess.Popen([sys.executable, "-m", "tests.hostwatch"],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                      cwd=os.path.dirname(os.path.dirname(__file__)))
        self._ask("mark")  # answers once it is watching
        return self.mark()

    def mark(self) -> HostWatch:
        self._ask("mark")
        self._steal0, self._wall0 = steal_s(), time.monotonic()
        return self

    def report(self) -> HostReport:
        wall = time.monotonic() - self._wall0
        stolen = steal_s() - self._steal0
        seen = self._ask("report")
        return HostReport(wall, int(seen["wakeups"]), float(seen["worst_late_s"]),
                          int(seen["stalls"]), stolen, os.cpu_count() or 1)

    def close(self) -> None:
        if self._proc is not None:
            try:
                self._proc.communicate(input="", timeout=5.0)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait(timeout=5.0)
            self._proc = None

    def _ask(self, what: str) -> dict[str, float]:
        """One request, one JSON answer within ANSWER_TIMEOUT_S. A watcher that is gone or
        does not answer reports nothing seen (then the host counts as quiet: no rerun)."""
        nothing = {"wakeups": 0, "worst_late_s": 0.0, "stalls": 0}
        proc = self._proc
        if proc is None or proc.stdin is None or proc.stdout is None or proc.poll() is not None:
            return nothing
        try:
            proc.stdin.write(what + "\n")
            proc.stdin.flush()
            ready, _, _ = select.select([proc.stdout], [], [], ANSWER_TIMEOUT_S)
            answer: dict[str, float] = json.loads(proc.stdout.readline()) if ready else nothing
        except (OSError, ValueError):  # a broken pipe, or a line cut short by its death
            return nothing
        return answer


def _watch() -> None:
    lock = threading.Lock()
    seen = {"wakeups": 0, "worst_late_s": 0.0, "stalls": 0}
    done = threading.Event()

    def serve() -> None:
        for line in sys.stdin:
            with lock:
                print(json.dumps(seen), flush=True)
                if line.strip() == "mark":
                    seen.update(wakeups=0, worst_late_s=0.0, stalls=0)
        done.set()

    threading.Thread(target=serve, daemon=True).start()
    while not done.is_set():
        before = time.monotonic()
        time.sleep(PERIOD_S)
        late = time.monotonic() - before - PERIOD_S
        with lock:
            seen["wakeups"] += 1
            seen["worst_late_s"] = max(seen["worst_late_s"], late)
            seen["stalls"] += late > STALL_S


if __name__ == "__main__":
    _watch()
