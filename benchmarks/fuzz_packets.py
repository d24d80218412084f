"""Fuzz AcousticCodec.decode with 10^5 modem packets and print what got through.

    python benchmarks/fuzz_packets.py [--packets N] [--seed S]

Packets are built from valid MAVLink 2 frames (pings and replies of vehicles 2 and 3,
as vehicle 1 receives them) by the faults a modem link produces: random bytes, bit flips,
truncations, concatenations (with garbage in between), and all of these mixed. For each
kind the table gives the packets decoded, exceptions that escaped ``decode`` (must be 0),
false messages (decoded messages that were never encoded: CRC-16 lets about 2**-16 of
length-byte corruptions through), the decode time and the rate. The last two rows give
the throughput on clean frames and on pure garbage.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply  # noqa: E402

Message = RangePing | RangeReply


def frame_pool() -> tuple[list[bytes], frozenset[Message]]:
    """256 frames per leader, MAVLink seq 0..255 in order, alternating leaders, so that
    cycling through the pool never repeats (src, seq) back to back (no duplicate drops)."""
    enc = {2: AcousticCodec(2, [1, 3]), 3: AcousticCodec(3, [1, 2])}
    frames = []
    for k in range(256):
        for src in (2, 3):
            msg: Message
            if k % 4 == 0:
                msg = RangePing(src, 1, k)
            else:
                msg = RangeReply(src, 1, k, ((k * 0.731) % 6.283) - 3.1415)
            frames.append(enc[src].encode(msg))
    expected = frozenset(m for f in frames for m in AcousticCodec(1, [2, 3]).decode(f))
    return frames, expected


def make_generators(rng: random.Random, frames: list[bytes]) -> dict[str, Callable[[], bytes]]:
    def garbage() -> bytes:
        return rng.randbytes(rng.randint(1, 40))

    def flipped() -> bytes:
        f = bytearray(rng.choice(frames))
        for bit in rng.sample(range(8 * len(f)), rng.randint(1, 8)):
            f[bit >> 3] ^= 1 << (bit & 7)
        return bytes(f)

    def truncated() -> bytes:
        f = rng.choice(frames)
        return f[: rng.randint(1, len(f) - 1)]

    def concatenated() -> bytes:
        parts = []
        for _ in range(rng.randint(2, 4)):
            parts.append(rng.choice(frames))
            if rng.random() < 0.5:
                parts.append(garbage())
        return b"".join(parts)

    def mixed() -> bytes:
        makers = (garbage, flipped, truncated, lambda: rng.choice(frames))
        return b"".join(rng.choice(makers)() for _ in range(rng.randint(1, 5)))

    return {
        "random bytes": garbage,
        "bit flips (1-8)": flipped,
        "truncations": truncated,
        "concatenations": concatenated,
        "mixed": mixed,
    }


def run(packets: list[bytes], expected: frozenset[Message]) -> tuple[int, int, float, int]:
    """Decode every packet with one receiving codec: (escaped, false, seconds, messages)."""
    codec = AcousticCodec(1, [2, 3])
    escaped = false = n_msgs = 0
    decode = codec.decode
    t0 = time.perf_counter()
    outs = []
    for p in packets:
        try:
            outs.append(decode(p))
        except Exception:  # decode promises never to raise: count any that does
            escaped += 1
    dt = time.perf_counter() - t0
    for msgs in outs:
        n_msgs += len(msgs)
        false += sum(1 for m in msgs if m not in expected)
    escaped += codec.stats.internal_errors
    return escaped, false, dt, n_msgs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packets", type=int, default=100_000, help="fuzzed packets in total")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    frames, expected = frame_pool()
    gens = make_generators(rng, frames)
    per_kind = max(1, args.packets // len(gens))

    rows = []
    totals = [0, 0, 0, 0.0]
    for name, gen in gens.items():
        pkts = [gen() for _ in range(per_kind)]
        escaped, false, dt, _ = run(pkts, expected)
        rows.append((name, len(pkts), escaped, false, dt))
        totals[0] += len(pkts)
        totals[1] += escaped
        totals[2] += false
        totals[3] += dt
    good = [frames[i % len(frames)] for i in range(per_kind)]
    g_esc, g_false, g_dt, g_msgs = run(good, expected)
    junk = [bytes(b for b in rng.randbytes(15) if b != 0xFD) or b"\x00" for _ in range(per_kind)]
    j_esc, j_false, j_dt, _ = run(junk, expected)

    head = f"{'packets kind':<24}{'packets':>9}{'escaped':>9}{'false':>7}{'time s':>9}{'pkt/s':>11}"
    print(head)
    print("-" * len(head))
    for name, n, esc, fal, dt in rows:
        print(f"{name:<24}{n:>9}{esc:>9}{fal:>7}{dt:>9.3f}{n / dt:>11.0f}")
    print("-" * len(head))
    n, esc, fal, dt = totals
    print(f"{'all fuzzed':<24}{n:>9}{esc:>9}{fal:>7}{dt:>9.3f}{n / dt:>11.0f}")
    print(f"{'good frames':<24}{len(good):>9}{g_esc:>9}{g_false:>7}{g_dt:>9.3f}"
          f"{len(good) / g_dt:>11.0f}")
    print(f"{'garbage (15 B, no 0xFD)':<24}{len(junk):>9}{j_esc:>9}{j_false:>7}{j_dt:>9.3f}"
          f"{len(junk) / j_dt:>11.0f}")
    if g_msgs != len(good):
        print(f"WARNING: {len(good) - g_msgs} good frames were not decoded", file=sys.stderr)
    return 1 if esc or g_esc or j_esc else 0


if __name__ == "__main__":
    sys.exit(main())
