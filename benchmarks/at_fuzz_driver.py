"""Fuzz the EvoLogics driver itself: 10^5 bad modem lines between real ranging messages.

    python benchmarks/at_fuzz_driver.py [--lines N] [--seed S]

Where ``benchmarks/at_fuzz.py`` scores the AT framer item by item, this feeds the same
kinds of bad lines to a real :class:`~medusa_onboard.links.modem.evologics.driver.EvologicsModem`
(its session, framer and notification handling, as its transport hands it bytes: reads of
1..200 bytes), between valid modem output whose ``RECVIM`` / ``RECVIMS`` payloads are the
project's real MAVLink range pings and replies, and decodes every packet the driver hands
over with the daemon's :class:`~medusa_onboard.acoustics.messages.AcousticCodec`, as the
core does. Per kind of bad line: exceptions out of the driver (must be 0), acoustic
messages out of the codec that were never sent ("false messages": must be 0; the AT
protocol has no checksum, MAVLink's CRC-16 is what stops a payload read wrong), messages
sent and not delivered ("lost": what a corrupted line took with it), and packets the
codec refused (the driver handed over bytes that were not a frame). The last kind is a
well-formed ``RECVIM`` whose payload, a real reply, has 1..8 flipped bits (what the
modem's own integrity check let through): the codec's CRC must refuse every one.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from at_fuzz import bad_lines  # noqa: E402

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply  # noqa: E402
from medusa_onboard.common.clock import LockstepClock  # noqa: E402
from medusa_onboard.links.modem.configs import EvologicsModemConfig  # noqa: E402
from medusa_onboard.links.modem.evologics import at  # noqa: E402
from medusa_onboard.links.modem.evologics.driver import EvologicsModem  # noqa: E402

KINDS = ("random bytes", "bad header byte", "bad field", "text truncations",
         "binary truncations", "wrong length", "payload bit flips")


def _message(rng: random.Random, k: int) -> RangePing | RangeReply:
    seq = k % 256
    if rng.random() < 0.5:
        return RangePing(1, rng.choice((2, 3)), seq, rng.randint(0, 5), rng.uniform(0, 60))
    return RangeReply(rng.choice((2, 3)), 1, seq, rng.uniform(-3.1, 3.1),
                      rng.uniform(-0.5, 0.5), rng.uniform(0.0, 0.2))


def _item(rng: random.Random, frame: bytes, us: int) -> at.OutputItem:
    if rng.random() < 0.5:
        return at.RecvIms(len(frame), 1, us, 240_000, -60, 150, 0.0, frame, None)
    return at.RecvIm(2, 1, "noack", 240_000, -60, 150, 0.0, frame, None)


async def fuzz_driver(kind: str, n_bad: int, seed: int) -> dict[str, float]:
    rng = random.Random(seed)
    flipper = AcousticCodec(2, (1, 3))

    def flipped() -> bytes:
        """A well-formed RECVIM whose payload, a real reply, lost 1..8 bits on the way."""
        good = flipper.encode(RangeReply(2, 1, rng.randrange(256), 1.0))
        frame = bytearray(good)
        while frame == good:  # flips that cancel pairwise leave a true frame: draw again
            for _ in range(rng.randint(1, 8)):
                frame[rng.randrange(len(frame))] ^= 1 << rng.randrange(8)
        return at.format_output(_item(rng, bytes(frame), 5))

    make_bad = flipped if kind == "payload bit flips" else bad_lines(rng)[kind]
    codecs = {i: AcousticCodec(i, (1, 2, 3)) for i in (1, 2, 3)}
    sent: set[tuple] = set()
    parts: list[bytes] = []
    for k in range(n_bad):
        msg = _message(rng, k)
        frame = codecs[msg.src].encode(msg)
        sent.add(_key(AcousticCodec(9, (1, 2, 3)).decode(frame)[0]))  # as it arrives
        parts.append(at.format_output(_item(rng, frame, 10_000 + 2_000_000 * k)))
        parts.append(make_bad())
    stream = b"".join(parts)
    drv = EvologicsModem(EvologicsModemConfig(local_address=9, rx_queue=100_000),
                         LockstepClock())
    escaped = 0
    t0 = time.perf_counter()
    i = 0
    while i < len(stream):
        n = rng.randint(1, 200)
        try:
            drv._on_data(stream[i : i + n])  # what the transport does with each read
        except Exception:  # noqa: BLE001 - counting what escapes is the point
            escaped += 1
        i += n
    elapsed = time.perf_counter() - t0
    listener = AcousticCodec(9, (1, 2, 3))
    got: set[tuple] = set()
    false = refused = 0
    for pkt in drv.ready():
        msgs = listener.decode(pkt.data)
        refused += not msgs
        for m in msgs:
            key = _key(m)
            if key in sent:
                got.add(key)
            else:
                false += 1
    await drv.close()
    return {"lines": n_bad, "escaped": escaped, "false": false, "lost": len(sent - got),
            "refused": refused, "time": elapsed}


def _key(m: RangePing | RangeReply) -> tuple:
    return (type(m).__name__, m.src, m.target, m.seq, round(getattr(m, "heading", 0.0), 6))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--lines", type=int, default=100_000, help="bad lines in all")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    logging.disable(logging.WARNING)  # the driver logs each bad line; the table counts them
    per = args.lines // len(KINDS)
    print(f"{'bad line kind':<22}{'lines':>8}{'escaped':>9}{'false':>7}{'lost':>6}"
          f"{'refused':>9}{'time s':>8}")
    print("-" * 69)
    total = {"lines": 0, "escaped": 0, "false": 0, "lost": 0, "refused": 0, "time": 0.0}
    for i, kind in enumerate(KINDS):
        r = asyncio.run(fuzz_driver(kind, per, args.seed + i))
        for key in total:
            total[key] += r[key]
        print(f"{kind:<22}{r['lines']:>8}{r['escaped']:>9}{r['false']:>7}{r['lost']:>6}"
              f"{r['refused']:>9}{r['time']:>8.2f}")
    print("-" * 69)
    t = total
    print(f"{'all':<22}{t['lines']:>8}{t['escaped']:>9}{t['false']:>7}{t['lost']:>6}"
          f"{t['refused']:>9}{t['time']:>8.2f}")


if __name__ == "__main__":
    main()
