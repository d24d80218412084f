"""The EvoLogics S2C AT grammar (medusa_onboard.links.modem.evologics.at): transcripts
written from the S2C guide's examples and the public drivers' field orders, reads split
and joined, binary payloads holding ``\\r\\n`` and commas, bad lines counted, the data
mode's escapes, round trips for every item, and a few thousand fuzzed lines."""

from __future__ import annotations

import random
import sys
from pathlib import Path

import pytest

from medusa_onboard.links.modem.evologics import at

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import at_fuzz  # noqa: E402


def feed_bytewise(framer: at.OutputFramer | at.InputFramer, data: bytes) -> list:
    out: list = []
    for i in range(len(data)):
        out += framer.feed(data[i : i + 1])
    return out


# ------------------------------------------------------------------ modem -> host
TRANSCRIPT = (
    b"OK\r\n"
    b"ERROR WRONG FORMAT\r\n"
    b"BUSY BACKOFF STATE\r\n"
    b"OUT OF CONTEXT\r\n"
    b"DELIVEREDIM,2\r\n"
    b"FAILEDIM,3\r\n"
    b"CANCELLEDIMS,2\r\n"
    b"EXPIREDIMS,2\r\n"
    b"SENDSTART,2,ims,74000,0\r\n"
    b"SENDEND,2,ims,2000000,74000\r\n"
    b"RECVSTART\r\n"
    b"RECVEND,2573421,74000,-45,180\r\n"
    b"RECVIMS,5,2,1,2573421,74000,-45,180,0.12,ab\r\nc\r\n"
    b"RECVIM,p0,4,2,1,ack,80000,-52,201,-0.40,a,b,\r\n"
    b"RECVFAILED,0.00,-80,3\r\n"
    b"PHYOFF\r\n"
    b"BITRATE,local,976\r\n"
    b"USBLANGLES,1.0,2.0,3,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0,0,-1.0\r\n"
)
EXPECTED = [
    at.Ok(),
    at.Error("WRONG FORMAT"),
    at.Busy("BACKOFF STATE"),
    at.Error("OUT OF CONTEXT"),
    at.ImReport("DELIVERED", "IM", 2),
    at.ImReport("FAILED", "IM", 3),
    at.ImReport("CANCELED", "IMS", 2),
    at.ImReport("EXPIRED", "IMS", 2),
    at.SendStart(2, "ims", 74000, 0),
    at.SendEnd(2, "ims", 2_000_000, 74000),
    at.RecvStart(),
    at.RecvEnd(2_573_421, 74000, -45, 180),
    at.RecvIms(2, 1, 2_573_421, 74000, -45, 180, 0.12, b"ab\r\nc"),
    at.RecvIm(2, 1, "ack", 80000, -52, 201, -0.40, b"a,b,", pid=0),
    at.RecvFailed(0.0, -80, 3),
    at.Phy(False),
    at.Notice("BITRATE", ("local", "976")),
    at.Notice("USBLANGLES", ("1.0", "2.0", "3", "0.1", "0.2", "0.3", "0.4", "0.5", "0.6",
                             "0.7", "0", "0", "-1.0")),
]


def test_a_modem_transcript_parses_to_its_items_whole_or_byte_by_byte() -> None:
    assert at.OutputFramer().feed(TRANSCRIPT) == EXPECTED
    framer = at.OutputFramer()
    assert feed_bytewise(framer, TRANSCRIPT) == EXPECTED
    assert framer.pending() == 0 and not framer.dropped


def test_any_split_of_the_stream_gives_the_same_items() -> None:
    rng = random.Random(7)
    for _ in range(200):
        framer = at.OutputFramer()
        out, i = [], 0
        while i < len(TRANSCRIPT):
            n = rng.randint(1, 40)
            out += framer.feed(TRANSCRIPT[i : i + n])
            i += n
        assert out == EXPECTED


def test_a_payload_holding_line_ends_and_notifications_is_read_by_its_length() -> None:
    sneaky = b"\r\nOK\r\nRECVIM,3,1,2,ack,1,-1,1,0.00,xyz\r\n"[:64]
    line = at.format_output(at.RecvIms(3, 1, 99, 7, -60, 10, 0.5, sneaky))
    framer = at.OutputFramer()
    assert feed_bytewise(framer, line + b"OK\r\n") == [
        at.RecvIms(3, 1, 99, 7, -60, 10, 0.5, sneaky), at.Ok()]
    assert not framer.dropped


def test_a_receive_start_is_the_timestamp_and_the_end_adds_the_duration() -> None:
    msg = at.RecvIms(2, 1, 2_573_421, 74000, -45, 180, 0.0, b"")
    assert at.reception_start_us(msg) == 2_573_421
    assert at.reception_end_us(msg) == 2_573_421 + 74000
    assert at.transmission_start_us(at.SendEnd(2, "ims", 2_000_000, 74000)) == 2_000_000
    assert at.us_to_s(2_573_421) == pytest.approx(2.573421)
    assert at.s_to_us(2.5734214) == 2_573_421


def test_bad_lines_are_counted_by_reason_and_the_framer_goes_on() -> None:
    bad = (
        b"SENDEND,2,ims,12x4,74000\r\n"  # a field is not a number
        b"DELIVEREDIM\r\n"  # a field is missing
        b"RECVIMS,5,2,1,2573421,74000\r\nOK\r\n"  # the header ends before its fields
        b"RECVIM,3,2,1,ack,1,-1,1,0.00,abcdef\r\n"  # 6 bytes where 3 were stated
        b"RECVIM,65," + b"1," * 7 + b"x" * 65 + b"\r\n"  # longer than an IM can be
        b"\xff\xfe\r\n"  # not ASCII
        b"HELLO THERE\r\n"  # no read outstanding
        b"RECVIM,2,1,1,maybe,1,-1,1,0.00,ab\r\n"  # a flag the grammar does not know
    )
    framer = at.OutputFramer()
    out = framer.feed(bad + TRANSCRIPT)
    assert out == [at.Ok(), *EXPECTED]
    assert framer.dropped == {
        "bad_timestamp": 1, "bad_DELIVEREDIM": 1, "bad_header": 1, "payload_end": 1,
        "bad_length": 1, "not_ascii": 1, "unknown": 1, "bad_flag": 1,
    }


def test_an_overlong_line_is_dropped_and_counted() -> None:
    framer = at.OutputFramer()
    assert framer.feed(b"x" * (at.MAX_LINE + 10)) == []
    assert framer.dropped["overlong"] == 1 and framer.pending() == 0
    assert framer.feed(b"OK\r\n") == [at.Ok()]


def test_a_read_value_is_taken_only_while_a_read_is_outstanding() -> None:
    framer = at.OutputFramer()
    assert framer.feed(b"1500\r\n") == [] and framer.dropped["unknown"] == 1
    framer.expect_value = True
    assert framer.feed(b"1500\r\nOK\r\n") == [at.Value("1500"), at.Ok()]


# ------------------------------------------------------------------ host -> modem
def test_host_commands_parse_whatever_the_end_of_line() -> None:
    stream = (
        b"AT!AL1\n" b"AT?AL\r" b"AT!CA1500\r\n" b"AT!L3\n" b"AT@ZX1\n" b"AT?CLOCK\n"
        b"AT?T\n" b"ATZ4\n" b"ATC\n" b"AT*SENDIMS,5,2,2000000,ab\r\nc\n"
        b"AT*SENDIMS,p1,2,2,,hi\r" b"AT*SENDIM,3,2,ack,a,b\n" b"AT*SENDPBM,1,3,x\n"
    )
    want = [
        at.Write("AL", "1"), at.Read("AL"), at.Write("CA", "1500"), at.Write("L", "3"),
        at.Write("ZX", "1", "@"), at.Read("CLOCK"), at.Read("T"), at.Reset(4),
        at.Command("C"), at.SendIms(2, b"ab\r\nc", 2_000_000), at.SendIms(2, b"hi", None, 1),
        at.SendIm(2, b"a,b", "ack"), at.SendPbm(3, b"x"),
    ]
    framer = at.InputFramer()
    assert feed_bytewise(framer, stream) == want
    assert not framer.dropped


def test_bad_commands_are_counted() -> None:
    framer = at.InputFramer()
    out = framer.feed(b"ATZ9\nAT*SENDIM,2,2,please,ab\nAT#X\nAT*SENDIMS,2,2,12a,xy\nATO\n")
    assert out == [at.Command("O")]
    assert framer.dropped == {"bad_reset": 1, "bad_flag": 1, "unknown": 1, "bad_usec": 1}


# ---------------------------------------------------------------------- data mode
def test_data_mode_answers_and_notifications_come_in_back_escapes_between_raw_data() -> None:
    stream = (
        b"burst bytes +" b"+++AT?AL:1:1\r\n" b"+++AT*SENDIMS:2:OK\r\n" b"more++"
        b"+++AT:13:DELIVEREDIM,2\r\n" b"+++AT*SENDIM:15:BUSY DELIVERING\r\n"
    )
    items = feed_bytewise(at.OutputFramer("data"), stream)
    raw = b"".join(i.data for i in items if isinstance(i, at.RawData))
    assert raw == b"burst bytes +more++"
    assert [i for i in items if not isinstance(i, at.RawData)] == [
        at.Value("1", "?AL"), at.Ok("*SENDIMS"), at.ImReport("DELIVERED", "IM", 2),
        at.Busy("DELIVERING", "*SENDIM")]


def test_data_mode_commands_and_the_guard_time_escape() -> None:
    framer = at.InputFramer("data")
    out = feed_bytewise(framer, b"payload" + at.format_command(at.Read("AL"), data_mode=True)
                        + b"+++")
    assert out == [at.RawData(b"p"), *[at.RawData(bytes([c])) for c in b"ayload"],
                   at.Read("AL")]
    assert framer.pending() == 3
    assert framer.guard_elapsed() == [at.GuardEscape()]
    assert framer.feed(b"+") == [] and framer.guard_elapsed() == [at.RawData(b"+")]


def test_request_tags_name_the_command_answered() -> None:
    assert at.request_tag(at.Read("AL")) == "?AL"
    assert at.request_tag(at.Write("ZX", "1", "@")) == "@ZX"
    assert at.request_tag(at.SendIms(2, b"x", 5)) == "*SENDIMS"
    assert at.request_tag(at.Reset(1)) == "Z"


# --------------------------------------------------------------------- round trips
@pytest.mark.parametrize("data_mode", [False, True])
def test_every_output_item_round_trips(data_mode: bool) -> None:
    rng = random.Random(11)
    items = [at_fuzz.random_output_item(rng) for _ in range(3000)]
    kinds = {type(i) for i in items}
    assert kinds >= {at.Ok, at.Error, at.Busy, at.RecvIm, at.RecvIms, at.RecvPbm,
                     at.RecvBurst, at.ImReport, at.BurstReport, at.SendStart, at.SendEnd,
                     at.RecvStart, at.RecvEnd, at.RecvFailed, at.Phy, at.Notice}
    if data_mode:
        items.append(at.Value("1500", "?CA"))
    stream = b"".join(at.format_output(i, data_mode=data_mode) for i in items)
    framer = at.OutputFramer("data" if data_mode else "command")
    assert framer.feed(stream) == items
    for item in items:
        assert at.parse_output(at.format_output(item)[:-2], request="") == item or (
            isinstance(item, at.Value))
    assert at.parse_output(b"1500", expect_value=True) == at.Value("1500")


@pytest.mark.parametrize("data_mode", [False, True])
def test_every_command_round_trips(data_mode: bool) -> None:
    rng = random.Random(12)
    cmds = [at_fuzz.random_command(rng) for _ in range(2000)]
    assert {type(c) for c in cmds} == {at.SendIm, at.SendIms, at.SendPbm, at.SendBurst,
                                       at.Read, at.Write, at.Reset, at.Command}
    stream = b"".join(at.format_command(c, data_mode=data_mode) for c in cmds)
    assert at.InputFramer("data" if data_mode else "command").feed(stream) == cmds
    for c in cmds:
        assert at.parse_command(at.format_command(c)[:-1]) == c


# -------------------------------------------------------------------------- fuzz
@pytest.mark.parametrize("kind", ["none (valid only)", "random bytes", "bad field",
                                  "text truncations", "bad header byte",
                                  "binary truncations", "wrong length"])
def test_fuzzed_lines_never_raise_and_detectable_faults_invent_nothing(kind: str) -> None:
    r = at_fuzz.fuzz(kind, 600, seed=3)
    assert r["escaped"] == 0
    if kind in ("none (valid only)", "random bytes", "bad field", "text truncations"):
        assert r["false"] == 0 and r["lost"] == 0


def test_fuzzed_data_mode_and_commands_invent_nothing() -> None:
    for r in (at_fuzz.fuzz("random bytes", 600, seed=4, data_mode=True),
              at_fuzz.fuzz_commands(600, seed=5)):
        assert r == {**r, "escaped": 0, "false": 0, "lost": 0}
