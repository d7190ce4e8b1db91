"""Child processes that are always stopped: on success, on failure and on Ctrl-C.

The flight test starts a SITL (and, in fault tests, other helpers) as real processes.
Each one is started in its own process group, waited for until it prints its ready
line (with a timeout that says what it waited for), and stopped by SIGINT, then
SIGTERM, then SIGKILL, each with a grace period, so no orphan outlives the run.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from pathlib import Path


class ChildError(RuntimeError):
    """A child that did not start, or died while it was needed."""

    exit_code = 2


class Child:
    """A supervised process whose stderr is kept (last lines) and scanned for a ready line."""

    def __init__(self, name: str, argv: Sequence[str], env: dict[str, str] | None = None,
                 cwd: str | Path | None = None, log_path: Path | None = None) -> None:
        self.name = name
        self.argv = list(argv)
        self._tail: deque[str] = deque(maxlen=40)
        self._ready = threading.Event()
        self._ready_marker = ""
        self._log = open(log_path, "w") if log_path else None  # noqa: SIM115
        full_env = dict(os.environ)
        full_env.update(env or {})
        full_env.setdefault("MAVLINK20", "1")
        full_env["PYTHONUNBUFFERED"] = "1"
        self.proc = subprocess.Popen(
            self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env=full_env, cwd=cwd,
            start_new_session=True)
        self._reader = threading.Thread(target=self._read, name=f"{name}-stderr", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self._tail.append(line.rstrip())
            if self._log:
                self._log.write(line)
                self._log.flush()
            if self._ready_marker and self._ready_marker in line:
                self._ready.set()

    def wait_ready(self, marker: str, timeout_s: float) -> None:
        """Block until a stderr line contains ``marker``; ChildError on timeout or death."""
        self._ready_marker = marker
        if any(marker in line for line in self._tail):
            return
        deadline = time.monotonic() + timeout_s
        while not self._ready.wait(0.05):
            if self.proc.poll() is not None:
                # its last words may still be in the pipe: the reader ends at EOF
                self._reader.join(timeout=2.0)
                if any(marker in line for line in self._tail):
                    return
                raise ChildError(f"{self.name} exited with code {self.proc.returncode} before "
                                 f"it was ready: {self.last_lines(3)}")
            if time.monotonic() > deadline:
                raise ChildError(f"{self.name} printed no '{marker}' within {timeout_s:.0f} s: "
                                 f"{self.last_lines(3)}")

    def last_lines(self, n: int = 5) -> str:
        lines = list(self._tail)[-n:]
        return " | ".join(lines) if lines else "(no output)"

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill_hard(self) -> None:
        """SIGKILL the whole process group at once (fault tests: a crash, not a shutdown)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(5.0)

    def stop(self, grace_s: float = 3.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL to the process group; returns the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                continue
        if self.proc.poll() is None:
            self.proc.wait(5.0)
        self._reader.join(1.0)
        if self._log:
            self._log.close()
            self._log = None
        return int(self.proc.returncode)


@contextlib.contextmanager
def supervised(*children: Child) -> Iterator[tuple[Child, ...]]:
    """Stop every child however the block ends, Ctrl-C and SIGTERM included."""
    previous = signal.getsignal(signal.SIGTERM)

    def _terminate(signum: int, frame: object) -> None:
        raise KeyboardInterrupt  # unwinds through the finally below

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        yield children
    finally:
        for child in reversed(children):
            child.stop()
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, previous)


# Run in front of a child's own argv (then exec'd away): the kernel SIGKILLs the child
# when the thread that started it ends (Linux PR_SET_PDEATHSIG, kept across exec), so a
# parent killed with SIGKILL, which no handler sees, leaves no orphan behind.
_DIE_WITH_PARENT = (
    "import ctypes, os, signal, sys\n"
    "parent = int(sys.argv[1])\n"
    "ctypes.CDLL(None).prctl(1, int(signal.SIGKILL))\n"
    "if os.getppid() != parent:\n"
    "    os._exit(137)\n"
    "os.execv(sys.argv[2], sys.argv[2:])\n")


def dying_with_parent(argv: Sequence[str]) -> list[str]:
    """``argv`` run so that the child dies with the thread that starts it (Linux; other
    systems get ``argv`` as it is). ``argv[0]`` must be a path, as ``sys.executable``."""
    if not sys.platform.startswith("linux"):
        return list(argv)
    return [sys.executable, "-c", _DIE_WITH_PARENT, str(os.getpid()), *argv]


def python_module_argv(module: str, *args: str) -> list[str]:
    """argv that runs ``python -m module args`` with this interpreter."""
    return [sys.executable, "-m", module, *args]
