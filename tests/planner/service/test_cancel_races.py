"""A stop request cancels the daemon's mission task; every wait inside it must pass the cancellation
on, also when what it waits for happens in the same event-loop iteration as the cancel.

Python 3.11's ``asyncio.wait_for`` does not: when the awaited future completes in the iteration the
outer task is cancelled in, it returns the result and the cancellation is lost (CPython gh-86296,
fixed in 3.12). The daemon's state waits wake on every received MAVLink batch, so during a take-off
with telemetry at 50 Hz a SIGINT could be swallowed: the mission flew on and no stop was logged (the
suite's ``test_stop_while_taking_off_holds_in_the_air`` once). The waits use ``asyncio.timeout``.

Each test sets the awaited event (or answers the command) and cancels the waiting task back to back,
without yielding in between: the race made deterministic. No fake: the real link and streamer objects,
no socket needed for the wait itself.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable

from planner.service.mavlink_link import MavlinkLink
from planner.service.setpoints import SetpointStreamer

#: The link is never opened: the waits need no socket.
UNOPENED = "udpin:127.0.0.1:14999"


async def _cancel_as_it_completes(
    start: Callable[[], Awaitable[object]], complete: Callable[[], None]
) -> None:
    task = asyncio.ensure_future(start())
    for _ in range(3):
        await asyncio.sleep(0)  # the task is now parked on its wait
    assert not task.done()
    complete()
    task.cancel()
    done, _ = await asyncio.wait({task}, timeout=1.0)
    assert task in done, "the cancelled wait is still running: the cancellation was swallowed"
    assert task.cancelled(), f"the wait returned {task.result()!r} instead of passing the cancellation on"


def test_a_state_wait_passes_a_cancel_on_when_a_frame_arrives_in_the_same_iteration() -> None:
    async def main() -> None:
        link = MavlinkLink(UNOPENED, transmit=False)
        await _cancel_as_it_completes(lambda: link.wait_for(lambda s: False, 5.0), link._changed.set)

    asyncio.run(main())


def test_a_command_passes_a_cancel_on_when_its_ack_arrives_in_the_same_iteration() -> None:
    async def main() -> None:
        link = MavlinkLink(UNOPENED, target_system=1, transmit=False)

        def ack() -> None:
            link._acks[400].set_result(0)

        await _cancel_as_it_completes(lambda: link.command(400, 1.0, timeout_s=5.0, retries=1), ack)

    asyncio.run(main())


def test_the_wait_for_a_sent_setpoint_passes_a_cancel_on() -> None:
    async def main() -> None:
        streamer = SetpointStreamer(MavlinkLink(UNOPENED, transmit=False), (0.0, 0.0))
        await _cancel_as_it_completes(lambda: streamer.wait_sent(5.0), streamer._sent_current.set)

    asyncio.run(main())


def test_the_waits_still_time_out() -> None:
    timeout_s = 0.05

    async def main() -> None:
        link = MavlinkLink(UNOPENED, target_system=1, transmit=False)
        assert await link.wait_for(lambda s: False, timeout_s) is False
        assert await link.command(400, 1.0, timeout_s=timeout_s, retries=2) is None
        streamer = SetpointStreamer(link, (0.0, 0.0))
        assert await streamer.wait_sent(timeout_s) is False

    asyncio.run(main())
