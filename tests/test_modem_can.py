"""CAN modem driver (ISO-TP over python-can): `virtual` bus in one process, `udp_multicast`
across two processes (loopback only: hop limit 0, interface-local group).

Timing is asserted as orderings and as bounds that follow from ISO-TP (the separation time
the receiver asks for) and from the start time given to the driver; the only other slack
is the event loop's own scheduling delay, measured while the test runs (modem_peers.LoopLag)
rather than guessed, since this VM's host stalls a process for ~100 ms at times.
"""

from __future__ import annotations

import asyncio
import importlib.util
import itertools
import os
import sys
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest
from modem_peers import EPS, LoopLag, wait_until

from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import CanModemConfig, ReceivedPacket, make_driver
from medusa_onboard.links.modem.can import LOOPBACK_MULTICAST_GROUP, CanModem

REPO = Path(__file__).resolve().parents[1]
_channels = itertools.count()


def run(coro: Coroutine[Any, Any, Any], timeout: float = 30.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))


def pair(**kw: Any) -> tuple[CanModemConfig, CanModemConfig]:
    """Two ends of one virtual bus with crossed ISO-TP ids."""
    ch = f"modem-test-{os.getpid()}-{next(_channels)}"
    a = CanModemConfig(interface="virtual", channel=ch, txid=0x123, rxid=0x321, **kw)
    b = CanModemConfig(interface="virtual", channel=ch, txid=0x321, rxid=0x123, **kw)
    return a, b


async def take(it: Any, timeout: float = 5.0) -> ReceivedPacket:
    return await asyncio.wait_for(it.__anext__(), timeout)


def test_virtual_round_trip_single_and_multi_frame() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        ca, cb = pair()
        a, b = make_driver(ca, clock, 1), make_driver(cb, clock, 2)
        await a.open()
        await b.open()
        assert a.report().up and b.report().up
        rx_a, rx_b = a.packets(), b.packets()
        sizes = [1, 6, 7, 8, 15, 33, 62, 63, 64]
        try:
            for n in sizes:
                data = bytes((i * 7 + n) & 0xFF for i in range(n))
                t0 = clock.now()
                await a.send(t0, lambda t, d=data: d)
                p = await take(rx_b)
                assert p.data == data
                # dated by its first frame, which leaves after the send was due
                assert t0 - EPS <= p.t_rx_start <= p.t_available
                await b.send(clock.now(), lambda t, d=data: d[::-1])  # and back
                assert (await take(rx_a)).data == data[::-1]
        finally:
            await a.close()
            await b.close()
            await a.close()  # idempotent
        ra, rb = a.report(), b.report()
        assert ra.packets_out == rb.packets_in == len(sizes)
        assert rb.packets_out == ra.packets_in == len(sizes)
        assert ra.bytes_out == rb.bytes_in == sum(sizes)
        assert ra.errors == rb.errors == 0
        assert not ra.up

    run(main())


def test_t_rx_start_is_the_first_frame_minus_rx_latency() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        ca, _ = pair()
        # the receiver asks for 10 ms between consecutive frames: 64 bytes = FF + 9 CF
        cb = ca.model_copy(
            update={"txid": ca.rxid, "rxid": ca.txid, "stmin": 10, "rx_latency": 0.3}
        )
        a, b = CanModem(ca, clock), CanModem(cb, clock)
        await a.open()
        await b.open()
        rx = b.packets()
        built: list[float] = []
        try:
            async with LoopLag() as lag:
                t_send = clock.now() + 0.2
                await a.send(t_send, lambda t: built.append(t) or bytes(64))
                p = await take(rx)
        finally:
            await a.close()
            await b.close()
        assert p.data == bytes(64)
        # built at t_send: its timer, at most one loop delay late
        assert t_send <= built[0] <= t_send + lag.late + EPS
        # the first frame (its bus time stamp, on our clock) leaves when the pump next
        # runs after the build: not before it, at most one loop delay after it
        t_first = p.t_rx_start + 0.3
        assert built[0] - EPS <= t_first <= built[0] + lag.late + EPS
        # dated by the first frame, not the last: the sender waits stmin = 10 ms before each
        # of the nine consecutive frames (isotp starts the separation timer on every flow
        # control, one per block of 8), so the packet is complete >= 90 ms after its first
        # frame; stalls only stretch that
        assert p.t_available - t_first >= 9 * 0.010 - EPS

    run(main())


def test_bad_bus_does_not_raise_and_drops_sends() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        cfg = CanModemConfig(interface="no_such_interface", channel="x", reopen_initial=5.0)
        drv = make_driver(cfg, clock, 1)
        await drv.open()
        await drv.send(clock.now(), lambda t: b"abc")
        await wait_until(lambda: drv.report().tx_dropped == 1, what="send dropped")
        await drv.close()
        rep = drv.report()
        assert not rep.up and rep.errors == 2 and rep.tx_dropped == 1
        assert rep.packets_out == 0

    run(main())


def test_udp_multicast_config_refuses_to_leave_the_host() -> None:
    with pytest.raises(ValueError, match="hop_limit"):
        CanModemConfig(interface="udp_multicast", channel="239.1.2.3", bus_kwargs={"hop_limit": 1})


ECHO = """
import asyncio, sys
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import CanModemConfig, make_driver

async def main():
    drv = make_driver(CanModemConfig.model_validate_json(sys.argv[1]), MonotonicClock(), 2)
    await drv.open()
    print("up" if drv.report().up else "down", flush=True)
    n = 0
    async for p in drv.packets():
        await drv.send(0.0, lambda t, d=p.data: d[::-1])
        n += 1
        if n == int(sys.argv[2]):
            await asyncio.sleep(0.5)
            break
    await drv.close()

asyncio.run(asyncio.wait_for(main(), 60))
"""


@pytest.mark.skipif(
    importlib.util.find_spec("msgpack") is None,
    reason="python-can's udp_multicast interface needs msgpack (the python-can[multicast] "
    "extra), which is not installed",
)
def test_udp_multicast_echo_across_processes(udp_port: Callable[..., int]) -> None:
    port = udp_port("::1")
    common = {"interface": "udp_multicast", "channel": LOOPBACK_MULTICAST_GROUP,
              "bus_kwargs": {"port": port, "fd": False}}
    ours = CanModemConfig(txid=0x41, rxid=0x42, **common)
    theirs = CanModemConfig(txid=0x42, rxid=0x41, **common)
    sizes = [3, 14, 15, 40, 64]

    async def main() -> None:
        clock = MonotonicClock()
        drv = make_driver(ours, clock, 1)
        await drv.open()
        if not drv.report().up:
            await drv.close()
            pytest.skip(f"udp_multicast bus unavailable here: {drv.report().last_error}")
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
        proc = await asyncio.create_subprocess_exec(
            sys.executable, "-c", ECHO, theirs.model_dump_json(), str(len(sizes)),
            stdout=asyncio.subprocess.PIPE, env=env, cwd=str(REPO),
        )
        try:
            assert proc.stdout is not None
            # the echo imports pydantic, python-can and isotp first: seconds under load
            line = await asyncio.wait_for(proc.stdout.readline(), 60.0)
            assert line.strip() == b"up"
            rx = drv.packets()
            for n in sizes:
                data = bytes(range(100, 100 + n))
                await drv.send(clock.now(), lambda t, d=data: d)
                p = await take(rx, 5.0)
                assert p.data == data[::-1]
                assert p.t_rx_start <= p.t_available
            assert await asyncio.wait_for(proc.wait(), 10.0) == 0
        finally:
            if proc.returncode is None:
                proc.kill()
                await asyncio.wait_for(proc.wait(), 10.0)
            await drv.close()
        rep = drv.report()
        assert rep.packets_out == rep.packets_in == len(sizes)
        assert rep.errors == 0

    run(main(), timeout=120.0)


# python-can's Notifier re-raises a reader-thread error after reporting it to the listener
@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_failed_bus_is_reopened() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        ca, cb = pair(reopen_initial=0.05, reopen_max=0.1)
        a, b = CanModem(ca, clock), CanModem(cb, clock)
        await a.open()
        await b.open()
        rx = b.packets()
        try:
            bus = a._bus
            assert bus is not None
            bus.shutdown()  # the adapter goes away under the driver
            await wait_until(
                lambda: a.report().reopens >= 1 and a.report().up, 5.0, "bus reopened"
            )
            await a.send(clock.now(), lambda t: b"after the failure")
            assert (await take(rx)).data == b"after the failure"
        finally:
            await a.close()
            await b.close()
        rep = a.report()
        assert rep.reopens == 1 and rep.errors >= 1 and "CAN bus failed" in str(rep.last_error)

    run(main())
