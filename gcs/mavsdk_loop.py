"""What the MAVSDK backend needs around MAVSDK itself: a loop thread, its calls, its errors.

MAVSDK-Python's API is asyncio; the flight procedure is a plain thread. ``AsyncioThread``
runs one event loop on a thread of its own where MAVSDK's plugins and the setpoint pump
live, and the procedure submits coroutines to it and waits. ``answer_of`` calls an
action without tying up a thread, ``mavsdk_failure`` says what a failed call did.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar

from gcs.link import LinkError

T = TypeVar("T")


class MavsdkFlightError(LinkError):
    """A MAVSDK call failed; carries MAVSDK's result name and the call (exit code 2)."""


class AsyncioThread:
    """An asyncio loop on a thread of its own: MAVSDK's plugins and our setpoint pump live
    there; ``run`` submits a coroutine from the flight's thread and waits for it (Ctrl-C
    there cancels it)."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, name="mavsdk-loop",
                                        daemon=True)
        self._thread.start()

    def run(self, coro: Coroutine[Any, Any, T]) -> T:
        future = asyncio.run_coroutine_threadsafe(coro, self.loop)
        try:
            return future.result()
        except BaseException:
            future.cancel()
            raise

    def close(self) -> None:
        async def cancel_the_rest() -> None:
            tasks = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in tasks:
                task.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)

        with contextlib.suppress(TimeoutError, asyncio.CancelledError):
            asyncio.run_coroutine_threadsafe(cancel_the_rest(), self.loop).result(5.0)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5.0)
        if not self._thread.is_alive():
            self.loop.close()


async def answer_of(plugin: Any, call: str, timeout_s: float) -> Any:
    """The result of MAVSDK ``plugin``'s action ``call`` ("arm"), through the C library's
    ``*_async`` form, within ``timeout_s`` (wall; else TimeoutError).

    The asyncio wrappers of MAVSDK 4.1 run the blocking call in the loop's executor, and a
    vehicle answering IN_PROGRESS for ever kept that thread, and with it the exit of the
    process, waiting for ever (measured: no exit in 90 s). An abandoned ``*_async`` call
    holds no thread. ``plugin`` is the asyncio wrapper; its ``_plugin`` the C binding."""
    loop = asyncio.get_running_loop()
    answer: asyncio.Future[Any] = loop.create_future()

    def settle(result: Any) -> None:
        if not answer.done():
            answer.set_result(result)

    def done(result: Any, _user_data: Any) -> None:  # on a MAVSDK thread
        with contextlib.suppress(RuntimeError):  # the loop is gone: nobody waits
            loop.call_soon_threadsafe(settle, result)

    getattr(plugin._plugin, call + "_async")(done)
    return await asyncio.wait_for(answer, timeout_s)


# What each MAVSDK call does, for the one line that says it failed.
_DOING = {"action.arm()": "arming", "action.hold()": "switching to HOLD",
          "action.land()": "landing", "offboard.start()": "switching to OFFBOARD"}


def mavsdk_failure(what: str, result: Any) -> str:
    """One line for a failed MAVSDK call: the call, its result enum's name, and what it
    was doing ("action.arm() failed: COMMAND_DENIED (arming)"). The result is MAVSDK's
    ActionResult/OffboardResult (an IntEnum, which formats as a bare number: hence the
    name), or a MavsdkError carrying one."""
    result = getattr(result, "result", result)
    name = getattr(result, "name", None) or str(result) or type(result).__name__
    doing = _DOING.get(what)
    return f"MAVSDK {what} failed: {name}" + (f" ({doing})" if doing else "")
