"""The ground station's MAVLink link: connection, own heartbeat, receive loop, waits.

One ``Link`` owns one pymavlink connection (``mavio.open_connection``: MAVSDK's
connection grammar, MAVLink 2). From ``open()`` on it sends its own HEARTBEAT at 1 Hz
(vehicle time, see ``gcs.clock``) as a ground station, and a receive thread decodes
everything that arrives, keeps the latest message of each type from the vehicle, and
hands messages to subscribers. Every wait has a timeout and an error that says what it
waited for and on which connection.

Hooks: ``add_listener(fn)`` sees every message sent (``"tx"``) and received (``"rx"``)
with its raw bytes, for the flight recorder.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from gcs.clock import Clock
from mavio.connection import ConnectionSpec, open_connection, parse_connection
from mavio.protocol import (
    NO_CUSTOM_MODE,
    NO_MODE_FLAGS,
    MavAutopilot,
    MavCmd,
    MavComponent,
    MavResult,
    MavState,
    MavType,
    entry_name,
    enum_name,
)
from mavio.signing import enable_signing

Listener = Callable[[Any, str, int], None]
"""``fn(msg, direction, wall_time_ns)``; direction ``"tx"`` or ``"rx"``; raw bytes are
``msg.get_msgbuf()``."""


class LinkError(RuntimeError):
    """A link problem a user can act on (no vehicle, no answer, refusal): exit code 2."""

    exit_code = 2


class LinkTimeout(LinkError):
    """Nothing that was waited for arrived in time."""


class CommandRefused(LinkError):
    """The vehicle answered a command with something other than ACCEPTED."""

    def __init__(self, what: str, result: int) -> None:
        self.result = result
        super().__init__(f"{what} refused by the vehicle: MAV_RESULT "
                         f"{enum_name(MavResult, result)}")


@dataclass(frozen=True)
class LinkConfig:
    """How to reach the vehicle. ``connect`` in MAVSDK's grammar (mavio.connection)."""

    connect: str
    system_id: int = 255
    component_id: int = MavComponent.MISSIONPLANNER
    heartbeat_rate_hz: float = 1.0
    signing_key: bytes | None = None
    clock: Clock = field(default_factory=Clock)
    #: Run the receive and heartbeat threads at a low real-time priority (SCHED_RR 5,
    #: best effort), below a real-time setpoint stream: a thread preempted by CPU-bound
    #: processes while it holds Python's GIL would otherwise stall the stream behind it.
    realtime: bool = False
    #: The vehicle's component to follow: its heartbeat must name a real autopilot (not
    #: MAV_AUTOPILOT_INVALID, as a companion computer, camera or gimbal sends). None: the
    #: first component whose heartbeat does. Other components of the vehicle are heard and
    #: counted (``Link.other_components``), never taken for the autopilot.
    autopilot_component: int | None = MavComponent.AUTOPILOT1


@dataclass(frozen=True)
class ComponentSeen:
    """Another component of the vehicle's system (MAV_TYPE and MAV_AUTOPILOT of its
    heartbeat, if it sent one) and how many messages the link ignored from it."""

    component_id: int
    mav_type: int | None
    autopilot: int | None
    messages: int

    def describe(self) -> str:
        kind = "no heartbeat" if self.mav_type is None else (
            f"{entry_name('MAV_TYPE', self.mav_type)}, "
            f"{entry_name('MAV_AUTOPILOT', self.autopilot)}")
        return f"component {self.component_id} ({kind}): {self.messages} messages ignored"


@dataclass(frozen=True)
class VehicleAddress:
    system_id: int
    component_id: int


class Link:
    """A MAVLink link to one vehicle. Use as a context manager, or ``open``/``close``."""

    def __init__(self, config: LinkConfig) -> None:
        self.config = config
        self.clock = config.clock
        self.spec: ConnectionSpec = parse_connection(config.connect)
        self._conn: Any = None
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._listeners: list[Listener] = []
        self._subscribers: list[tuple[frozenset[str] | None, queue.Queue[Any]]] = []
        self._latest: dict[str, tuple[float, Any]] = {}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.vehicle: VehicleAddress | None = None
        self._first_autopilot: Any = None
        self._others: dict[int, ComponentSeen] = {}
        self.rx_count = 0
        self.tx_count = 0
        self._boot_wall_s = time.monotonic()

    # ---- life cycle ---------------------------------------------------------------
    def open(self) -> Link:
        try:
            self._conn = open_connection(self.spec, self.config.system_id,
                                         self.config.component_id)
        except OSError as err:
            raise LinkError(f"cannot open {self.spec}: {err.strerror or err}") from None
        if self.config.signing_key is not None:
            enable_signing(self._conn, self.config.signing_key)
        # The opener and the heartbeat wait on the clock; the receiver may be its own.
        self.clock.adopt(threading.current_thread())
        self._recv = self.clock.bind(self, self._conn)
        for target, name in ((self._receive_loop, "mavlink-rx"),
                             (self._heartbeat_loop, "mavlink-heartbeat")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            if target == self._heartbeat_loop:
                self.clock.adopt(thread)
            thread.start()
            self._threads.append(thread)
        return self

    def close(self) -> None:
        self._stop.set()
        self.clock.unbind()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._threads.clear()
        if self._conn is not None:
            with contextlib.suppress(OSError):
                self._conn.close()
            self._conn = None

    def __enter__(self) -> Link:
        return self.open() if self._conn is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def mav(self) -> Any:
        """The pymavlink MAVLink object, for ``*_encode`` constructors."""
        if self._conn is None:
            raise LinkError(f"link {self.spec} is not open")
        return self._conn.mav

    def add_listener(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def time_boot_ms(self) -> int:
        """Our own time since the link opened, in vehicle milliseconds."""
        return int(self.clock.now_s() * 1000) & 0xFFFFFFFF

    # ---- sending ------------------------------------------------------------------
    def send(self, msg: Any, notify: bool = True) -> None:
        """Encode, sign if enabled, write; listeners see it as ``"tx"`` (unless not to
        ``notify``: a lockstep clock's own traffic is the simulation's, not the flight's)."""
        if self._conn is None:
            raise LinkError(f"link {self.spec} is not open")
        with self._send_lock:
            try:
                self._conn.mav.send(msg)
            except OSError as err:
                raise LinkError(f"cannot send on {self.spec}: {err.strerror or err}") from None
            self.tx_count += 1
        if notify:
            self._notify(msg, "tx")

    def _raise_priority(self) -> None:
        if self.config.realtime:
            with contextlib.suppress(AttributeError, OSError):  # pid 0: this thread
                os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(5))

    def _heartbeat_loop(self) -> None:
        self._raise_priority()
        period_s = 1.0 / self.config.heartbeat_rate_hz
        deadline = self.clock.now_s()
        while self.clock.wait_until(deadline, self._stop):
            with contextlib.suppress(LinkError, OSError):
                self.send(self.mav.heartbeat_encode(MavType.GCS, MavAutopilot.INVALID,
                                                    NO_MODE_FLAGS, NO_CUSTOM_MODE,
                                                    MavState.ACTIVE))
            deadline += period_s

    # ---- receiving ----------------------------------------------------------------
    def _receive_loop(self) -> None:
        self._raise_priority()
        recv = self._recv
        while not self._stop.is_set():
            try:
                msg = recv(blocking=True, timeout=0.2)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            except Exception:  # pymavlink raises bare errors on some corrupt frames
                continue
            if msg is None:
                continue
            kind = msg.get_type()
            if kind == "BAD_DATA":
                continue
            vehicle = self.vehicle
            if vehicle is not None and msg.get_srcSystem() != vehicle.system_id:
                continue
            if vehicle is not None and msg.get_srcComponent() != vehicle.component_id:
                # a companion computer, camera or gimbal of the same vehicle: not the
                # autopilot, whose heartbeat and answers are the only ones we act on
                self._note_other(msg)
                continue
            self.rx_count += 1
            now = self.clock.now_s()
            with self._state_lock:
                self._latest[kind] = (now, msg)
                if kind == "HEARTBEAT" and self._first_autopilot is None and \
                        self._follows(msg):
                    self._first_autopilot = msg
                subscribers = list(self._subscribers)
            # Answers addressed to another ground station on the same vehicle (an ACK,
            # a MISSION_REQUEST_INT) are not ours; 0 is broadcast.
            target = getattr(msg, "target_system", 0)
            if target in (0, self.config.system_id):
                for kinds, q in subscribers:
                    if kinds is None or kind in kinds:
                        q.put((now, msg))
            self._notify(msg, "rx")

    def _note_other(self, msg: Any) -> None:
        comp = msg.get_srcComponent()
        with self._state_lock:
            seen = self._others.get(comp, ComponentSeen(comp, None, None, 0))
            if msg.get_type() == "HEARTBEAT":
                seen = ComponentSeen(comp, int(msg.type), int(msg.autopilot), seen.messages)
            self._others[comp] = dataclasses.replace(seen, messages=seen.messages + 1)

    @property
    def other_components(self) -> tuple[ComponentSeen, ...]:
        """The vehicle's other components heard since it was bound (ignored)."""
        with self._state_lock:
            return tuple(self._others.values())

    def _follows(self, hb: Any) -> bool:
        """Is this heartbeat from the autopilot we are to follow?"""
        wanted = self.config.autopilot_component
        return _is_autopilot(hb) and (wanted is None or hb.get_srcComponent() == wanted)

    def _notify(self, msg: Any, direction: str) -> None:
        now_ns = self.clock.log_time_ns()
        for fn in self._listeners:
            with contextlib.suppress(Exception):  # a recorder must never stop the link
                fn(msg, direction, now_ns)

    def latest(self, kind: str) -> tuple[float, Any] | None:
        """(vehicle-time of receipt, message) of the newest ``kind`` from the vehicle."""
        with self._state_lock:
            return self._latest.get(kind)

    @contextlib.contextmanager
    def subscribe(self, kinds: Iterable[str] | None = None) -> Iterator[queue.Queue[Any]]:
        """A queue of (receipt time, message) for ``kinds`` (all if None), from now on.

        Subscribe *before* sending a request, so the answer cannot slip past.
        """
        q: queue.Queue[Any] = queue.Queue()
        entry = (frozenset(kinds) if kinds is not None else None, q)
        with self._state_lock:
            self._subscribers.append(entry)
        try:
            yield entry[1]
        finally:
            with self._state_lock:
                self._subscribers.remove(entry)

    def next_message(self, q: queue.Queue[Any], deadline_s: float) -> Any | None:
        """The next message from ``q`` before the vehicle-time ``deadline_s``, or None."""
        entry = self.next_entry(q, deadline_s)
        return None if entry is None else entry[1]

    def next_entry(self, q: queue.Queue[Any], deadline_s: float) -> tuple[float, Any] | None:
        """(receipt time, message): the next from ``q`` before ``deadline_s``, or None."""
        return self.clock.next_entry(q, deadline_s)

    def wait_message(self, kinds: Iterable[str], what: str, timeout_s: float,
                     condition: Callable[[Any], bool] | None = None) -> Any:
        """Block for a message of ``kinds`` passing ``condition``; LinkTimeout saying
        ``what`` was awaited and where."""
        deadline = self.clock.now_s() + timeout_s
        with self.subscribe(kinds) as q:
            while True:
                msg = self.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(f"no {what} on {self.spec} within {timeout_s:g} s")
                if condition is None or condition(msg):
                    return msg

    # ---- the vehicle --------------------------------------------------------------
    def wait_vehicle(self, timeout_s: float) -> Any:
        """Wait for an autopilot's HEARTBEAT (not a GCS's, not a companion's: one that
        names a real autopilot, from ``config.autopilot_component``); bind the link to
        its system and component."""
        wanted = self.config.autopilot_component
        which = "" if wanted is None else f" component {wanted}"
        deadline = self.clock.now_s() + timeout_s
        # Subscribe before looking at the one that came before anybody waited: a
        # HEARTBEAT arriving between the look and the subscription is then not lost.
        with self.subscribe(["HEARTBEAT"]) as q:
            with self._state_lock:
                hb = self._first_autopilot
            while hb is None:
                msg = self.next_message(q, deadline)
                if msg is None:
                    raise LinkTimeout(
                        f"no HEARTBEAT from an autopilot{which} (is the vehicle running and "
                        f"sending to this address?) on {self.spec} within {timeout_s:g} s")
                if self._follows(msg):
                    hb = msg
        vehicle = self.vehicle = VehicleAddress(hb.get_srcSystem(), hb.get_srcComponent())
        with self._state_lock:  # forget what others said before we chose
            self._latest = {k: v for k, v in self._latest.items()
                            if (v[1].get_srcSystem(), v[1].get_srcComponent())
                            == (vehicle.system_id, vehicle.component_id)}
        return hb

    def target(self) -> VehicleAddress:
        if self.vehicle is None:
            raise LinkError(f"no vehicle bound on {self.spec}; call wait_vehicle first")
        return self.vehicle

    def command_long(self, command: int, params: tuple[float, ...] = (), what: str = "",
                     timeout_s: float = 1.0, retries: int = 3,
                     deadline_s: float | None = None) -> Any:
        """COMMAND_LONG, retried (confirmation counting up) until a COMMAND_ACK for it.

        ACKs for other commands are ignored. IN_PROGRESS stops the retries and keeps the
        wait open, but never past the command's overall deadline: ``deadline_s``, else
        ``command_deadline_s(command)``, and never less than the retries take. Then
        LinkTimeout; anything but ACCEPTED raises CommandRefused.
        """
        vehicle = self.target()
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        label = what or f"MAV_CMD {command}"
        overall_s = max(deadline_s if deadline_s is not None else command_deadline_s(command),
                        (retries + 1) * timeout_s)
        give_up = self.clock.now_s() + overall_s
        in_progress = 0
        with self.subscribe(["COMMAND_ACK"]) as q:
            for attempt in range(retries + 1):
                if in_progress == 0:
                    self.send(self.mav.command_long_encode(
                        vehicle.system_id, vehicle.component_id, command, attempt, *p))
                deadline = min(give_up, self.clock.now_s() + timeout_s)
                while True:
                    ack = self.next_message(q, deadline)
                    if ack is None:
                        break
                    if ack.command != command:
                        continue
                    if ack.result == MavResult.IN_PROGRESS:  # the final answer follows
                        in_progress += 1
                        deadline = min(give_up, self.clock.now_s() + timeout_s)
                        continue
                    if ack.result != MavResult.ACCEPTED:
                        raise CommandRefused(label, ack.result)
                    return ack
                if self.clock.now_s() >= give_up:
                    break
        if in_progress:
            raise LinkTimeout(f"no final COMMAND_ACK for {label} on {self.spec} within its "
                              f"{overall_s:g} s deadline: the vehicle answered IN_PROGRESS "
                              f"{in_progress} times")
        raise LinkTimeout(f"no COMMAND_ACK for {label} on {self.spec} after "
                          f"{retries + 1} tries of {timeout_s:g} s")


# Overall deadline of each command the ground station sends, vehicle seconds, IN_PROGRESS
# answers included (docs/ground-station.md): arming, mode changes, take-off and landing
# are answered at once by PX4 and ArduPilot (the change itself is watched in the
# heartbeat, with its own timeout); message requests likewise.
COMMAND_DEADLINES_S: dict[int, float] = {
    MavCmd.COMPONENT_ARM_DISARM: 5.0,
    MavCmd.DO_SET_MODE: 5.0,
    MavCmd.NAV_TAKEOFF: 5.0,
    MavCmd.NAV_LAND: 5.0,
    MavCmd.MISSION_START: 5.0,
    MavCmd.SET_MESSAGE_INTERVAL: 4.0,
    MavCmd.REQUEST_MESSAGE: 4.0,
}
DEFAULT_COMMAND_DEADLINE_S = 5.0


def command_deadline_s(command: int) -> float:
    """The overall deadline of ``command`` (COMMAND_DEADLINES_S, else the default)."""
    return COMMAND_DEADLINES_S.get(command, DEFAULT_COMMAND_DEADLINE_S)


def _is_autopilot(hb: Any) -> bool:
    return bool(hb.type != MavType.GCS and hb.autopilot != MavAutopilot.INVALID)

