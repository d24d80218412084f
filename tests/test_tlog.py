"""The daemon's log files: .tlog round trips (and mavlogdump.py), JSON lines, CSV tables."""

from __future__ import annotations

import json
import logging
import math
import struct
import subprocess
import sys
from pathlib import Path

import pymavlink
import pytest

from medusa_onboard.daemon.logs import CsvLog, JsonLinesHandler, TlogStats, TlogWriter, read_tlog
from medusa_onboard.dialect import install as dialect_install
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.base import pack

T0 = 1_700_000_000_000_000  # us since the Unix epoch (2023-11-14)


def _frames() -> list[bytes]:
    m1, m2 = mavlink.MAVLink(None, 1, 1), mavlink.MAVLink(None, 2, 1)
    return [
        pack(m1, m1.medusa_range_ping_encode(2, 7)),
        pack(m2, m2.medusa_range_reply_encode(1, 7, 41)),
        pack(m2, m2.medusa_coordination_encode(1_500_000, 12.5)),
        pack(m1, m1.heartbeat_encode(12, 8, 0, 0, 4)),
        pack(m1, m1.named_value_float_encode(1500, b"z2_hat", 13.25)),
    ]


def test_records_round_trip_with_big_endian_unix_us_stamps(tmp_path: Path) -> None:
    path = tmp_path / "a.tlog"
    frames = _frames()
    w = TlogWriter(path)
    for i, f in enumerate(frames):
        w.write(f, T0 + 100_000 * i)
    w.flush()  # readable before close
    data = path.read_bytes()
    assert data[:8] == struct.pack(">Q", T0) and data[8:8 + len(frames[0])] == frames[0]
    assert list(read_tlog(path)) == [(T0 + 100_000 * i, f) for i, f in enumerate(frames)]
    w.close()
    assert w.frames == len(frames) and w.bytes == len(data)


def test_writer_stamps_with_its_clock_and_appends(tmp_path: Path) -> None:
    path = tmp_path / "b.tlog"
    ticks = iter([T0, T0 + 1])
    w = TlogWriter(path, clock=lambda: next(ticks))
    w.write(_frames()[0])
    w.close()
    w.write(_frames()[1])  # closed: ignored
    w2 = TlogWriter(path)
    w2.write(_frames()[1], T0 + 5)
    w2.close()
    assert [t for t, _ in read_tlog(path)] == [T0, T0 + 5]


def test_default_stamp_is_the_wall_clock(tmp_path: Path) -> None:
    import time

    path = tmp_path / "c.tlog"
    before = time.time_ns() // 1000
    with_clock = TlogWriter(path)
    with_clock.write(_frames()[0])
    with_clock.close()
    ((t, _),) = read_tlog(path)
    assert before <= t <= time.time_ns() // 1000


def test_malformed_records_are_counted_and_the_reader_resynchronises() -> None:
    frames = _frames()
    bad_crc = bytearray(frames[1])
    bad_crc[-2] ^= 0x55
    blob = b"".join([
        struct.pack(">Q", T0) + frames[0],
        b"\x00\x01garbage\xfd",  # junk between records
        struct.pack(">Q", T0 + 1) + frames[2],
        struct.pack(">Q", T0 + 2) + bytes(bad_crc),  # a corrupted frame
        struct.pack(">Q", T0 + 3) + frames[3],
        struct.pack(">Q", T0 + 4) + frames[4][:-5],  # cut short at the end
    ])
    st = TlogStats()
    got = list(read_tlog(blob, st))
    assert got == [(T0, frames[0]), (T0 + 1, frames[2]), (T0 + 3, frames[3])]
    assert st.records == 3 and st.malformed == 3
    assert st.skipped_bytes == 10 + 8 + len(bad_crc) + 8 + len(frames[4]) - 5


def test_install_copies_the_dialect_where_pymavlink_looks(tmp_path: Path) -> None:
    dst = dialect_install.install(tmp_path)
    assert dst == tmp_path / "medusa.py"
    assert dialect_install.is_installed(tmp_path)
    assert (tmp_path / "medusa.xml").read_bytes() == (
        Path(dialect_install.__file__).with_name("medusa.xml").read_bytes())
    dst.write_text("# stale\n")
    assert not dialect_install.is_installed(tmp_path)
    assert dialect_install.target_dir() == Path(pymavlink.__file__).resolve().parent / (
        "dialects/v20")


def test_mavlogdump_decodes_our_messages_once_the_dialect_is_installed(tmp_path: Path) -> None:
    assert dialect_install.main([]) == 0
    assert dialect_install.main(["--check"]) == 0
    path = tmp_path / "run.tlog"
    w = TlogWriter(path)
    for i, f in enumerate(_frames()):
        w.write(f, T0 + 100_000 * i)
    w.close()
    tool = Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"
    res = subprocess.run([sys.executable, str(tool), "--dialect", "medusa", "--format", "json",
                          str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    msgs = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    assert [m["meta"]["type"] for m in msgs] == [
        "MEDUSA_RANGE_PING", "MEDUSA_RANGE_REPLY", "MEDUSA_COORDINATION", "HEARTBEAT",
        "NAMED_VALUE_FLOAT"]
    assert msgs[0]["meta"]["timestamp"] == pytest.approx(T0 / 1e6)
    assert msgs[1]["data"] == {"target_system": 1, "seq": 7, "heading": 41, "crab": 0,
                               "late": 0}
    assert msgs[2]["data"] == {"time_usec": 1_500_000, "gamma": 12.5, "pause_vote": 0}
    assert msgs[4]["data"]["name"] == "z2_hat"


def test_json_lines_handler_writes_one_strict_json_object_per_record(tmp_path: Path) -> None:
    path = tmp_path / "v.log"
    h = JsonLinesHandler(path)
    logger = logging.getLogger("test_tlog.json")
    logger.propagate = False
    logger.setLevel(logging.INFO)
    logger.addHandler(h)
    try:
        logger.info("start %s", "x", extra={"event": "start", "sysid": 2})
        logger.info("values", extra={"values": [1.0, math.nan]})
        logger.debug("not kept")
        try:
            raise RuntimeError("boom")
        except RuntimeError:
            logger.exception("failed", extra={"event": "error", "where": Path("/x")})
        h.flush()
        lines = path.read_text().splitlines()
    finally:
        logger.removeHandler(h)
        h.close()
    objs = [json.loads(s) for s in lines]
    assert [o["event"] for o in objs] == ["start", "log", "error"]
    assert objs[0]["msg"] == "start x" and objs[0]["sysid"] == 2 and objs[0]["level"] == "info"
    assert objs[1]["values"] == [1.0, None]  # NaN is not JSON: null
    assert "RuntimeError: boom" in objs[2]["exc"] and objs[2]["where"] == "/x"
    assert all(o["logger"] == "test_tlog.json" for o in objs)


def test_csv_log_header_once_full_precision_and_fixed_width(tmp_path: Path) -> None:
    path = tmp_path / "r.csv"
    log = CsvLog(path, ["t", "leader", "range", "accepted"])
    log.write([0.1 + 0.2, 2, 1 / 3, True])
    with pytest.raises(ValueError):
        log.write([1.0, 2])
    log.close()
    log = CsvLog(path, ["t", "leader", "range", "accepted"])
    log.write([1.0, 3, math.nan, False])
    log.close()
    lines = path.read_text().splitlines()
    assert lines == ["t,leader,range,accepted", f"{0.1 + 0.2!r},2,{1 / 3!r},1", "1.0,3,nan,0"]
    assert float(lines[1].split(",")[2]) == 1 / 3
