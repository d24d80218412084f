"""MAVLink 2 signing: 10^5 forged and fuzzed frames at one FrameVerifier, and its costs.

    python benchmarks/signing.py [--frames N] [--seed S] [--state DIR]

Forgeries are MEDUSA_COORDINATION frames of the other leader (sysid 3) built the ways an
attacker without the key can: signed with a wrong key at random timestamps (far future
included), unsigned, a recorded good frame replayed, a good frame with one bit flipped,
truncated or extended, and random bytes. For each kind the table gives the frames checked,
how many were accepted (must be 0), exceptions (must be 0) and the time per check; after
every 1000 forgeries one good frame, freshly signed by pymavlink's signer, must be OK (the
"next good one" column counts failures: must be 0). The last rows are the costs a link
pays per good frame: signing (pymavlink), checking in memory, and checking with the
state file rewritten atomically (tmp + fsync + os.replace) in ``--state`` (default: a
temporary folder; the daemons use their log folder).
"""

from __future__ import annotations

import argparse
import hashlib
import platform
import random
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from medusa_onboard.dialect import medusa as mavlink  # noqa: E402
from medusa_onboard.links.signing import (  # noqa: E402
    FrameVerifier,
    Verdict,
    generate_key,
    setup_signing,
    signature_block,
)
from medusa_onboard.links.vehicle.base import pack  # noqa: E402


def signed_by_hand(frame: bytes, key: bytes, timestamp: int, link_id: int) -> bytes:
    """``frame`` (unsigned MEDUSA_COORDINATION) signed with ``key`` at ``timestamp``."""
    body = bytearray(frame)
    body[2] |= 0x01
    crc = mavlink.x25crc(body[1:-2])
    crc.accumulate(bytes([mavlink.MAVLink_medusa_coordination_message.crc_extra]))
    body[-2:] = crc.crc.to_bytes(2, "little")
    body += signature_block(link_id, timestamp)
    return bytes(body) + hashlib.sha256(key + bytes(body)).digest()[:6]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--state", type=Path, default=None)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    key, wrong = generate_key(), generate_key()
    tx = mavlink.MAVLink(None, 3, 1)
    setup_signing(tx, key, link_id=3)
    plain = mavlink.MAVLink(None, 3, 1)

    def good() -> bytes:
        return pack(tx, tx.medusa_coordination_encode(rng.getrandbits(40), rng.random()))

    def unsigned() -> bytes:
        return pack(plain, plain.medusa_coordination_encode(rng.getrandbits(64), rng.random()))

    recorded = [good() for _ in range(64)]

    def flip(f: bytes) -> bytes:
        b = bytearray(f)
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        return bytes(b)

    kinds: dict[str, Callable[[], bytes]] = {
        "wrong key, random stamp": lambda: signed_by_hand(
            unsigned(), wrong, rng.getrandbits(48), 3),
        "wrong key, largest stamp": lambda: signed_by_hand(unsigned(), wrong, 2**48 - 1, 3),
        "unsigned": unsigned,
        "replayed good frame": lambda: rng.choice(recorded),
        "good frame, one bit flipped": lambda: flip(good()),
        "good frame, truncated": lambda: (lambda f: f[:rng.randrange(len(f))])(good()),
        "good frame + junk": lambda: good() + rng.randbytes(rng.randint(1, 8)),
        "random bytes": lambda: rng.randbytes(rng.randint(0, 300)),
    }
    v = FrameVerifier(key)
    for f in recorded:  # the recorded frames were accepted once
        assert v.check(f) is Verdict.OK
    per_kind = max(1, args.frames // len(kinds))
    print(f"# machine: {platform.machine()}, {platform.python_version()}, "
          f"{args.frames} forged frames, seed {args.seed}")
    print("| kind | frames | accepted | exceptions | next good one failed | us per check |")
    print("|---|---|---|---|---|---|")
    total_ok = total_exc = total_next = 0
    for name, make in kinds.items():
        frames = [make() for _ in range(per_kind)]
        ok = exc = next_bad = 0
        t0 = time.perf_counter()
        for i, f in enumerate(frames, 1):
            try:
                ok += v.check(f) is Verdict.OK
            except Exception:
                exc += 1
            if i % 1000 == 0:
                next_bad += v.check(good()) is not Verdict.OK
        dt = time.perf_counter() - t0
        total_ok, total_exc, total_next = total_ok + ok, total_exc + exc, total_next + next_bad
        print(f"| {name} | {per_kind} | {ok} | {exc} | {next_bad} | "
              f"{1e6 * dt / per_kind:.1f} |")
    print(f"| **all** | {per_kind * len(kinds)} | {total_ok} | {total_exc} | {total_next} | |")

    n = 20_000
    t0 = time.perf_counter()
    frames = [good() for _ in range(n)]
    t_sign = (time.perf_counter() - t0) / n
    v2 = FrameVerifier(key)
    t0 = time.perf_counter()
    for f in frames:
        v2.check(f)
    t_mem = (time.perf_counter() - t0) / n
    with tempfile.TemporaryDirectory(dir=args.state) as d:
        v3 = FrameVerifier(key, Path(d) / "rx.json")
        m = 500
        t0 = time.perf_counter()
        for f in [good() for _ in range(m)]:
            v3.check(f)
        t_file = (time.perf_counter() - t0) / m
    print()
    print("| per good frame | us |")
    print("|---|---|")
    print(f"| pack + sign (pymavlink) | {1e6 * t_sign:.1f} |")
    print(f"| check, in memory | {1e6 * t_mem:.1f} |")
    print(f"| check + state file rewrite (fsync) in {args.state or tempfile.gettempdir()} "
          f"| {1e6 * t_file:.0f} |")
    if total_ok or total_exc or total_next:
        sys.exit(1)


if __name__ == "__main__":
    main()
