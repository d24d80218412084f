"""Fuzz the EvoLogics AT grammar's framer with 10^5 modem lines and print what got through.

    python benchmarks/at_fuzz.py [--lines N] [--seed S]

A stream of valid modem output (every answer and notification kind, binary payloads with
``\\r\\n`` and commas inside) is interleaved with bad lines of one kind per row, cut into
reads of random size and fed to :class:`OutputFramer` (command mode; the last row uses
the data-mode back escape). For each kind: the bad lines fed, exceptions that escaped the
framer (must be 0), false messages, valid items lost, and the time. A false message is
an item that neither a valid line nor a bad line makes when fed alone to a fresh framer:
a bad line that is itself well formed (a truncated number is still a number) makes its
own item and is not counted, so "false" counts what the FRAMING invented or swallowed
(a payload read as lines, a line read as a payload). Kinds:

* random bytes: 1..60 random bytes and ``\\r\\n``;
* bad header byte: one byte of a valid line's text part (keyword and fields, never the
  payload) replaced by a non-printable byte;
* bad field: one comma field of a valid notification replaced by letters;
* text truncations: a text line cut short;
* binary truncations: a ``RECV*`` line cut inside its payload;
* wrong length: a ``RECV*`` line whose length field is off by 1..8.

The last two are corruptions an AT stream cannot always detect (the protocol has no
checksum): a line whose payload is not where its header says can only be resynchronised
at a line end, and one inside the payload gives the rest of the payload to the line
parser (the planted ``OK`` lines come out), or the stated end may fall on a later line's
``\\r\\n`` and swallow it. The ``plain`` rows repeat them with plain random payloads.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from medusa_onboard.links.modem.evologics import at  # noqa: E402

BINARY = (at.RecvIm, at.RecvIms, at.RecvPbm, at.RecvBurst)


PLANTED = [True]
"""Whether payloads get ``\\r\\n``, commas and whole ``\\r\\nOK\\r\\n`` lines planted in them
(half of them; the adversarial case) or are plain random bytes."""


def payload(rng: random.Random, n_max: int = 64) -> bytes:
    """Random payload bytes, with ``\\r\\n`` and commas in half of them (see :data:`PLANTED`)."""
    data = bytearray(rng.randbytes(rng.randint(0, n_max)))
    if data and PLANTED[0] and rng.random() < 0.5:
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(data))
            data[i : i + 2] = rng.choice([b"\r\n", b",", b"\r\nOK\r\n", b"\n"])
    return bytes(data[:n_max])


def random_output_item(rng: random.Random) -> at.OutputItem:
    """One valid modem item of a random kind, with random fields."""
    a, b = rng.randint(1, 254), rng.randint(1, 255)
    us, dur = rng.randint(0, 2**40), rng.randint(0, 5_000_000)
    rssi, integ, vel = rng.randint(-120, -10), rng.randint(0, 300), rng.randint(-500, 500) / 100
    pid = rng.choice([None, rng.randint(0, 255)])
    makers: list[Callable[[], at.OutputItem]] = [
        lambda: at.Ok(),
        lambda: at.Error(rng.choice(["WRONG FORMAT", "NOT ACCEPTED", "OUT OF CONTEXT", ""])),
        lambda: at.Busy(rng.choice(["BACKOFF STATE", "DELIVERING", "CLOCK"])),
        lambda: at.RecvIm(a, b, rng.choice(at.IM_FLAGS), dur, rssi, integ, vel, payload(rng),
                          pid),
        lambda: at.RecvIms(a, b, us, dur, rssi, integ, vel, payload(rng), pid),
        lambda: at.RecvPbm(a, b, dur, rssi, integ, vel, payload(rng), pid),
        lambda: at.RecvBurst(a, b, rng.randint(0, 13_900), rssi, integ, dur, vel,
                             payload(rng, 200), pid),
        lambda: at.ImReport(*rng.choice([("DELIVERED", "IM"), ("FAILED", "IM"),
                                         ("CANCELED", "IMS"), ("EXPIRED", "IMS")]), b),
        lambda: at.BurstReport(rng.choice(["DELIVERED", "FAILED"]), rng.randint(0, 999), b),
        lambda: at.SendStart(b, rng.choice(["im", "ims", "pbm"]), dur, rng.randint(0, 9999)),
        lambda: at.SendEnd(b, rng.choice(["im", "ims", "pbm"]), us, dur),
        lambda: at.RecvStart(),
        lambda: at.RecvEnd(us, dur, rssi, integ),
        lambda: at.RecvFailed(vel, rssi, integ),
        lambda: at.Phy(rng.random() < 0.5),
        lambda: at.Notice("BITRATE", ("local", str(rng.randint(100, 13900)))),
        lambda: at.Notice("SRCLEVEL", (str(rng.randint(0, 3)),)),
    ]
    return rng.choice(makers)()


def random_command(rng: random.Random) -> at.CommandItem:
    """One valid host command of a random kind."""
    dst = rng.randint(0, 255)
    pid = rng.choice([None, rng.randint(0, 255)])
    makers: list[Callable[[], at.CommandItem]] = [
        lambda: at.SendIm(dst, payload(rng), rng.choice(at.IM_FLAGS), pid),
        lambda: at.SendIms(dst, payload(rng), rng.choice([None, rng.randint(0, 2**40)]), pid),
        lambda: at.SendPbm(dst, payload(rng), pid),
        lambda: at.SendBurst(dst, payload(rng, 1024), pid),
        lambda: at.Read(rng.choice(["AL", "CA", "L", "T", "CLOCK", "ZX", "RI"])),
        lambda: at.Write(rng.choice(["AL", "CA", "L"]), str(rng.randint(0, 1600))),
        lambda: at.Write("ZX", str(rng.randint(0, 1)), "@"),
        lambda: at.Reset(rng.randint(0, 4)),
        lambda: at.Command(rng.choice(["C", "O", "H0", "A", "I0", "&V", "&W"])),
    ]
    return rng.choice(makers)()


def _text_span(line: bytes, item: at.OutputItem) -> int:
    """How many leading bytes of ``line`` are text (header), not payload."""
    return len(line) - 2 - (len(item.data) if isinstance(item, BINARY) else 0)


def bad_lines(rng: random.Random) -> dict[str, Callable[[], bytes]]:
    def random_bytes() -> bytes:
        return rng.randbytes(rng.randint(1, 60)) + b"\r\n"

    def header_byte() -> bytes:
        item = random_output_item(rng)
        line = bytearray(at.format_output(item))
        i = rng.randrange(_text_span(bytes(line), item))
        line[i] = rng.choice([*range(0, 10), 11, 12, *range(14, 32), *range(127, 256)])
        return bytes(line)

    def bad_field() -> bytes:
        while not isinstance(item := random_output_item(rng), at.SendEnd | at.RecvEnd
                             | at.SendStart | at.ImReport | at.RecvIms | at.RecvIm):
            pass
        line = at.format_output(item)
        head = line[: _text_span(line, item)].split(b",")
        k = rng.randrange(1, len(head) - (1 if isinstance(item, BINARY) else 0))
        head[k] = b"x" * rng.randint(1, 4)
        return b",".join(head) + line[_text_span(line, item):]

    def text_truncation() -> bytes:
        while isinstance(item := random_output_item(rng), BINARY):
            pass
        line = at.format_output(item)[:-2]
        return line[: rng.randrange(max(1, len(line)))] + b"\r\n"

    def binary_truncation() -> bytes:
        while not isinstance(item := random_output_item(rng), BINARY) or not item.data:
            pass
        line = at.format_output(item)[:-2]
        cut = _text_span(line + b"\r\n", item) + rng.randrange(len(item.data))
        return line[:cut] + b"\r\n"

    def wrong_length() -> bytes:
        while not isinstance(item := random_output_item(rng), BINARY):
            pass
        line = at.format_output(item)
        n = len(item.data)
        wrong = max(0, n + rng.choice([-1, 1]) * rng.randint(1, 8))
        if wrong == n:
            wrong = n + 1
        key = b",%d," % n
        i = line.index(key)
        return line[:i] + b",%d," % wrong + line[i + len(key):]

    def nothing() -> bytes:
        return b""

    return {
        "none (valid only)": nothing, "random bytes": random_bytes,
        "bad header byte": header_byte, "bad field": bad_field,
        "text truncations": text_truncation, "binary truncations": binary_truncation,
        "wrong length": wrong_length,
    }


def _feed(framer: at.OutputFramer, stream: bytes, rng: random.Random) -> list[at.OutputItem]:
    out: list[at.OutputItem] = []
    i = 0
    while i < len(stream):
        n = rng.randint(1, 200)
        out += framer.feed(stream[i : i + n])
        i += n
    return out


def fuzz_commands(n_bad: int, seed: int) -> dict[str, float]:
    """The emulator's side: valid host commands between random-byte lines, fed to
    :class:`InputFramer`; same columns as :func:`fuzz`."""
    rng = random.Random(seed)
    make_bad = bad_lines(rng)["random bytes"]
    valid = [random_command(rng) for _ in range(n_bad)]
    parts, allowed = [], []
    for cmd in valid:
        parts.append(at.format_command(cmd, eol=rng.choice([b"\n", b"\r", b"\r\n"])))
        bad = make_bad()
        parts.append(bad)
        allowed += at.InputFramer().feed(bad)
    t0 = time.perf_counter()
    escaped = 0
    try:
        out = _feed(at.InputFramer(), b"".join(parts), rng)
    except Exception:  # noqa: BLE001 - counting what escapes is the point
        escaped, out = 1, []
    return {"lines": n_bad, "escaped": escaped, **_score(out, valid, allowed),
            "time": time.perf_counter() - t0}


def _score(out: list, valid: list, allowed: list) -> dict[str, int]:
    """False messages (neither valid nor made by a bad line alone) and valid items lost."""
    remaining, allowed = list(valid), list(allowed)
    false = 0
    for o in out:
        if o in remaining:
            remaining.remove(o)
        elif o in allowed:
            allowed.remove(o)
        else:
            false += 1
    return {"false": false, "lost": len(remaining)}


def fuzz(kind: str, n_bad: int, seed: int, data_mode: bool = False,
         planted: bool = True) -> dict[str, float]:
    """Feed ``n_bad`` bad lines of ``kind`` between valid items; count what went wrong."""
    PLANTED[0] = planted
    rng = random.Random(seed)
    make_bad = bad_lines(rng)[kind]
    mode = "data" if data_mode else "command"
    valid: list[at.OutputItem] = []
    allowed: list[at.OutputItem] = []
    parts: list[bytes] = []
    for _ in range(n_bad):
        item = random_output_item(rng)
        valid.append(item)
        parts.append(at.format_output(item, data_mode=data_mode))
        bad = make_bad()
        parts.append(bad)
        allowed += at.OutputFramer(mode).feed(bad)
    framer = at.OutputFramer(mode)
    t0 = time.perf_counter()
    escaped = 0
    try:
        out = _feed(framer, b"".join(parts), rng)
    except Exception:  # noqa: BLE001 - counting what escapes is the point
        escaped, out = 1, []
    elapsed = time.perf_counter() - t0
    out = [o for o in out if not isinstance(o, at.RawData)]
    allowed = [o for o in allowed if not isinstance(o, at.RawData)]
    return {"lines": n_bad, "escaped": escaped, **_score(out, valid, allowed), "time": elapsed}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--lines", type=int, default=100_000, help="bad lines in all")
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    kinds = list(bad_lines(random.Random(0)))
    per = args.lines // len(kinds)
    print(f"{'bad line kind':<26}{'lines':>8}{'escaped':>9}{'false':>7}{'lost':>6}"
          f"{'time s':>8}{'lines/s':>10}")
    print("-" * 74)
    rows = [(k, fuzz(k, per, args.seed + i)) for i, k in enumerate(kinds)]
    for k in ("binary truncations", "wrong length"):
        rows.append((f"{k}, plain", fuzz(k, per, args.seed, planted=False)))
    rows.append(("random bytes, data mode", fuzz("random bytes", per, args.seed, True)))
    rows.append(("commands, random bytes", fuzz_commands(per, args.seed)))
    for name, r in rows:
        rate = 2 * r["lines"] / r["time"] if r["time"] else 0.0
        print(f"{name:<26}{r['lines']:>8}{r['escaped']:>9}{r['false']:>7}{r['lost']:>6}"
              f"{r['time']:>8.3f}{rate:>10.0f}")


if __name__ == "__main__":
    main()
