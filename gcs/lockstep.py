"""Lockstep: a ground-station clock that is the vehicle's, advanced by the flight itself.

A SITL in strict lockstep (``sitl --speed 0 --strict-lockstep``, sitl/runner.py) moves
its clock only as far as the ground station's SYSTEM_TIME releases it. ``LockstepClock``
is a gcs.clock.Clock whose time is that vehicle time; the link's receive thread, given to
it by ``bind``, drives it one step (``step_s``, 20 ms) at a time:

1. let every thread of the ground station that waits on this clock (the flight
   procedure, the heartbeat, the setpoint stream: ``adopt``) look at the new step, one
   at a time in that order, each running until it waits again, so that whatever they
   send at this vehicle time is on the wire, in an order that does not vary, before
2. SYSTEM_TIME(time_boot_ms = now + step): the vehicle handles what came, runs to there
   and waits;
3. a TIMESYNC fence once its telemetry shows it there (or every ``FENCE_POLL_S`` of wall
   time): the answer carries the vehicle's time and comes after everything the vehicle
   sent before it, so it closes the step;
4. what arrived in the step goes to the link's subscribers, the time becomes now + step,
   and the waiting threads look again.

The ground station thus decides at vehicle times that do not depend on how fast any
process ran: the same flight gives the same figures on an idle and on a saturated
machine. Waiting threads look only at step boundaries, so a message is seen up to one
step after the vehicle sent it (the link has no delay in vehicle time: no setpoint lead).
What arrived before the first fence is dropped (the vehicle's hello at time 0 may or may
not have found the socket open). Wall time enters only as a guard: a vehicle that answers
no fence for ``answer_timeout_s`` stalls the clock and every wait raises LinkTimeout.
The releases, fences and their answers are not shown to the link's listeners (the
recorder): they are the simulation's clock, not the flight.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from gcs.clock import Clock
from gcs.link import LinkTimeout

STEP_S = 0.02
FENCE_POLL_S = 0.02  # wall seconds without an answer before another fence goes
ANSWER_TIMEOUT_S = 30.0  # wall seconds without an answer: the vehicle has stopped
_LOOK_S = 0.05  # a waiting thread looks at its stop event this often (wall)
_TOLERANCE_S = 1e-6  # the answer is the vehicle clock in ns; its steps divide the step


class LockstepClock(Clock):
    """Vehicle time for a ground station flying a SITL in strict lockstep (see above).

    A Clock by interface (every method is its own; it is mutable, unlike a Clock)."""

    is_vehicle_clock = True

    def __init__(self, step_s: float = STEP_S, answer_timeout_s: float = ANSWER_TIMEOUT_S
                 ) -> None:
        if not 0.001 <= step_s <= 1.0:
            raise ValueError(f"lockstep step must be 1 ms..1 s, got {step_s} s")
        self.step_s = step_s
        self.answer_timeout_s = answer_timeout_s
        self._cv = threading.Condition()
        self._now_s = 0.0
        self._generation = 0  # steps completed; 0 until the first fence was answered
        self._delivering = False  # a step's messages are being handed out
        self._participants: list[threading.Thread] = []
        self._turn = 0  # index of the participant that may look now (see _holder)
        self._stalled: str | None = None
        self._closed = False
        self._epoch_ns = time.time_ns()
        self._link: Any = None
        self._conn: Any = None
        self._batch: deque[Any] = deque()
        self._target_ms: int | None = None  # released to, not yet confirmed
        self._fence_ids: set[int] = set()
        self._heard = False  # anything from the vehicle yet (someone to fence)
        self._fenced = False  # a fence went since the last release
        self._last_fence_wall = -float("inf")
        self._progress_wall = time.monotonic()  # the last release or answer
        self.steps = 0
        self.fences = 0

    def __repr__(self) -> str:
        return (f"LockstepClock(step_s={self.step_s:g}, now_s={self._now_s:.3f}, "
                f"steps={self.steps})")

    # ---- the Clock interface ------------------------------------------------------
    def now_s(self) -> float:
        return self._now_s

    def wall_s(self, vehicle_s: float) -> float:
        return vehicle_s  # no fixed ratio; only for display

    def silent_too_long(self, silence_s: float, timeout_s: float) -> bool:
        return silence_s > timeout_s

    def sleep(self, vehicle_s: float) -> None:
        self.sleep_until(self._now_s + vehicle_s)

    def sleep_until(self, deadline_s: float, stop: threading.Event | None = None) -> float:
        self._wait(lambda: self._now_s >= deadline_s - 1e-9, stop)
        return self._now_s - deadline_s

    def wait_until(self, deadline_s: float, stop: threading.Event) -> bool:
        return self._wait(lambda: self._now_s >= deadline_s - 1e-9, stop)

    def next_entry(self, q: queue.Queue[Any], deadline_s: float) -> Any | None:
        got: list[Any] = []

        def ready() -> bool:
            try:
                got.append(q.get_nowait())
                return True
            except queue.Empty:
                return self._now_s >= deadline_s - 1e-9

        self._wait(ready)
        return got[0] if got else None

    def log_time_ns(self) -> int:
        """The log time of a message: the wall clock at the clock's creation plus the
        vehicle time, so a log's times are as reproducible as the flight."""
        return self._epoch_ns + round(self._now_s * 1e9)

    def adopt(self, thread: threading.Thread) -> None:
        with self._cv:
            if thread not in self._participants:
                self._participants.append(thread)

    def bind(self, link: Any, conn: Any) -> Callable[..., Any]:
        self._link, self._conn = link, conn
        self._progress_wall = time.monotonic()
        return self._receive

    def unbind(self) -> None:
        with self._cv:
            self._closed = True
            self._participants.clear()
            self._cv.notify_all()

    # ---- the waiting side ---------------------------------------------------------
    def _wait(self, ready: Callable[[], bool], stop: threading.Event | None = None) -> bool:
        """Block until ``ready()``; False when ``stop`` was set or the clock closed first;
        LinkTimeout if it stalled. ``ready`` is looked at only with the turn (below)."""
        me = threading.current_thread()
        with self._cv:
            if me not in self._participants and not self._closed:
                self._participants.append(me)
            while True:
                if self._stalled is not None:
                    raise LinkTimeout(self._stalled)
                holder = self._holder()
                if self._closed or (stop is not None and stop.is_set()):
                    if holder is me:
                        self._turn += 1
                        self._cv.notify_all()
                    return False
                if holder is me and self._generation > 0 and not self._delivering:
                    if ready():
                        return True  # it runs with the turn until it waits again
                    self._turn += 1  # looked and must wait: the next one's turn
                    self._cv.notify_all()
                self._cv.wait(_LOOK_S)

    def _holder(self) -> threading.Thread | None:
        """The participant whose turn it is (held lock); None once all have looked.

        After each step the participants look in the order they came, one at a time:
        the first whose wait is over runs until it waits again, then the next looks.
        Threads woken together would otherwise race (the stream's tick against the
        procedure's ``play``: a step apart from one run to the next)."""
        while self._turn < len(self._participants):
            thread = self._participants[self._turn]
            if thread.ident is None or thread.is_alive():
                return thread
            self._turn += 1  # it has ended
        return None

    def _quiescent(self) -> bool:
        """Has every participant looked at this step, and is each of them waiting?"""
        return self._holder() is None

    # ---- the driving side (the link's receive thread) ----------------------------
    def _receive(self, blocking: bool = True, timeout: float = 0.2) -> Any | None:
        """The rx thread's recv_match: the last step's messages, one per call; between
        steps, it drives the next step (and returns None now and then, so the thread
        can see that the link is closing)."""
        if self._batch:
            return self._batch.popleft()
        if self._delivering:
            with self._cv:  # the step's messages are all with the subscribers: announce
                self._delivering = False
                self._generation += 1
                self._turn = 0
                self.steps += 1
                self._cv.notify_all()
            return None
        if self._closed or self._stalled is not None:
            time.sleep(min(timeout, _LOOK_S))
            return None
        if self._generation > 0 and self._target_ms is None:
            if not self._wait_quiescent(timeout):
                return None
            self._release()
        self._read(min(timeout, FENCE_POLL_S))
        return None

    def _wait_quiescent(self, timeout: float) -> bool:
        end = time.monotonic() + timeout
        with self._cv:
            while not self._quiescent():
                left = end - time.monotonic()
                if left <= 0 or self._closed:
                    return False
                self._cv.wait(left)
            return not self._closed

    def _release(self) -> None:
        self._target_ms = round((self._now_s + self.step_s) * 1000)
        self._fenced = False
        self._last_fence_wall = self._progress_wall = time.monotonic()
        link = self._link
        link.send(link.mav.system_time_encode(0, self._target_ms & 0xFFFFFFFF), notify=False)

    def _fence(self) -> None:
        self.fences += 1
        fence_id = -self.fences  # negative: never a TIMESYNC probe's stamp (ns of a clock)
        self._fence_ids.add(fence_id)
        self._fenced = True
        self._last_fence_wall = time.monotonic()
        link = self._link
        link.send(link.mav.timesync_encode(0, fence_id), notify=False)

    def _read(self, timeout: float) -> None:
        msg = self._conn.recv_match(blocking=True, timeout=timeout)
        if msg is not None and msg.get_type() == "TIMESYNC" and int(msg.tc1) != 0 \
                and int(msg.ts1) in self._fence_ids:
            self._answered(int(msg.tc1) / 1e9)
            return
        if msg is not None:
            if self._generation == 0:
                self._heard = True  # before the first fence: heard, not kept
            else:
                self._batch.append(msg)
                stamp = getattr(msg, "time_boot_ms", None)
                if not self._fenced and self._target_ms is not None and stamp is not None \
                        and int(stamp) >= self._target_ms - 1:
                    self._fence()  # it is there: ask it to say so after all it sent
                    return
        now_wall = time.monotonic()
        if self._heard and now_wall - self._last_fence_wall >= FENCE_POLL_S:
            self._fence()
        elif now_wall - self._progress_wall > self.answer_timeout_s:
            self._stall()

    def _answered(self, vehicle_s: float) -> None:
        self._progress_wall = time.monotonic()
        if self._generation == 0:
            self._batch.clear()
            self._complete(round(vehicle_s * 1000) / 1000.0)
            return
        target_ms = self._target_ms
        if target_ms is not None and vehicle_s >= target_ms / 1000.0 - _TOLERANCE_S:
            self._target_ms = None
            self._complete(target_ms / 1000.0)
        else:
            self._fenced = False  # asked too early: ask again once it shows it is there

    def _complete(self, now_s: float) -> None:
        with self._cv:
            self._now_s = now_s
            self._delivering = True  # the batch goes out; then _receive announces the step
            self._fence_ids.clear()

    def _stall(self) -> None:
        what = ("no answer from the vehicle" if self._generation == 0 else
                f"the vehicle did not reach {self._now_s + self.step_s:.3f} s")
        with self._cv:
            self._stalled = (f"lockstep clock stalled at vehicle time {self._now_s:.3f} s: "
                             f"{what} within {self.answer_timeout_s:g} s of wall time (is the "
                             "SITL running with --speed 0 --strict-lockstep?)")
            self._cv.notify_all()
