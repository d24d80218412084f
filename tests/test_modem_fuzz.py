"""Fuzzing the receive path: random bytes, bit flips, truncations and concatenations of
valid frames, through the serial driver over a pty and straight into AcousticCodec.decode.

Properties: no exception escapes, every byte comes out of the driver in exactly one
packet (in order), and no message is decoded that was not encoded. MAVLink's CRC-16 lets
about 2**-16 of length-byte corruptions through (see medusa_onboard.acoustics.messages), so the
searches are derandomized to keep the suite reproducible.
"""

from __future__ import annotations

import asyncio
import os
import tty
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import SerialModemConfig
from medusa_onboard.links.modem.serial import SerialModem


def _pool() -> tuple[list[bytes], frozenset[RangePing | RangeReply]]:
    """Valid frames from vehicles 2 and 3, and the messages they decode to."""
    enc = {2: AcousticCodec(2, [1, 3]), 3: AcousticCodec(3, [1, 2])}
    frames: list[bytes] = []
    for i in range(48):
        src = 2 + i % 2
        if i % 3 == 0:
            msg: RangePing | RangeReply = RangePing(src, 1, i)
        else:
            msg = RangeReply(src, 1, i, (i * 0.37) % 6.28 - 3.14)
        frames.append(enc[src].encode(msg))
    expected = frozenset(m for f in frames for m in AcousticCodec(1, [2, 3]).decode(f))
    assert len(expected) == len(frames)
    return frames, expected


FRAMES, EXPECTED = _pool()


@st.composite
def pieces(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["frame", "flipped", "truncated", "random", "marker"]))
    if kind == "random":
        return draw(st.binary(min_size=1, max_size=40))
    if kind == "marker":  # a start marker with a random header: the worst garbage
        return b"\xfd" + draw(st.binary(min_size=1, max_size=12))
    frame = bytearray(draw(st.sampled_from(FRAMES)))
    if kind == "flipped":
        for bit in draw(st.lists(st.integers(0, 8 * len(frame) - 1), min_size=1, max_size=4)):
            frame[bit >> 3] ^= 1 << (bit & 7)
    elif kind == "truncated":
        frame = frame[: draw(st.integers(1, len(frame) - 1))]
    return bytes(frame)


packets = st.lists(pieces(), min_size=1, max_size=12).map(b"".join)


def _check_decode(codec: AcousticCodec, data: bytes) -> None:
    msgs = codec.decode(data)  # must not raise
    false = [m for m in msgs if m not in EXPECTED]
    assert not false, f"decoded messages that were never encoded: {false}"
    assert codec.stats.internal_errors == 0


@settings(derandomize=True, max_examples=800, deadline=None)
@given(packets)
def test_decode_never_raises_nor_invents_messages(data: bytes) -> None:
    _check_decode(AcousticCodec(1, [2, 3]), data)


# ---------------------------------------------------------------- through the serial driver


class PtyRig:
    """A serial driver on a pty, with its own event loop kept across examples."""

    GAP = 0.05
    BETWEEN = 0.25  # between two writes: longer than a VM stall, so they never coalesce

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self.clock = MonotonicClock()
        self.master, slave = os.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        os.close(slave)
        cfg = SerialModemConfig(port=name, inter_byte_gap=self.GAP, rx_queue=1000)
        self.drv = SerialModem(cfg, self.clock)
        self.loop.run_until_complete(asyncio.wait_for(self.drv.open(), 5.0))
        assert self.drv.report().up
        self.stream = self.drv.packets()

    def push(self, parts: list[bytes]) -> list[bytes]:
        return self.loop.run_until_complete(asyncio.wait_for(self._push(parts), 5.0))

    async def _push(self, parts: list[bytes]) -> list[bytes]:
        n = sum(map(len, parts))
        for i, part in enumerate(parts):
            if i:
                await asyncio.sleep(self.BETWEEN)  # a gap: must end a packet
            os.write(self.master, part)
        out: list[bytes] = []
        while sum(map(len, out)) < n:
            out.append((await self.stream.__anext__()).data)
        return out

    def close(self) -> None:
        self.loop.run_until_complete(asyncio.wait_for(self.drv.close(), 5.0))
        os.close(self.master)
        self.loop.close()


@pytest.fixture(scope="module")
def rig() -> Iterator[PtyRig]:
    r = PtyRig()
    yield r
    r.close()


@settings(
    derandomize=True,
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(st.lists(packets, min_size=1, max_size=2))
def test_serial_driver_passes_every_byte_and_invents_nothing(
    rig: PtyRig, parts: list[bytes]
) -> None:
    out = rig.push(parts)
    data = b"".join(parts)
    assert b"".join(out) == data  # every byte in exactly one packet, in order
    if len(parts) == 2:  # the gap between the two writes is a packet boundary
        ends = [sum(map(len, out[: i + 1])) for i in range(len(out))]
        assert len(parts[0]) in ends
    codec = AcousticCodec(1, [2, 3])
    for p in out:
        _check_decode(codec, p)
    rep: Any = rig.drv.report()
    assert rep.errors == 0
