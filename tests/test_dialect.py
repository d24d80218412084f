"""The MEDUSA MAVLink dialect: generation is reproducible, frames are small, wire protocol 2."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from medusa_onboard.dialect import generate
from medusa_onboard.dialect import medusa as m


def _mav(sysid: int = 1) -> m.MAVLink:
    return m.MAVLink(None, srcSystem=sysid, srcComponent=1)


def test_regenerating_gives_the_committed_file_byte_for_byte(tmp_path: Path) -> None:
    out = tmp_path / "medusa.py"
    generate.generate(out)
    assert out.read_bytes() == generate.PY_PATH.read_bytes()


def test_check_detects_a_stale_file(tmp_path: Path) -> None:
    stale = tmp_path / "medusa.py"
    stale.write_bytes(generate.PY_PATH.read_bytes() + b"\n# edited by hand\n")
    assert generate.is_up_to_date(stale) is False
    assert generate.main(["--check"]) == 0


def test_common_xml_comes_from_the_installed_pymavlink() -> None:
    d = generate.definitions_dir()
    assert (d / "common.xml").is_file()
    assert "pymavlink" in d.parts or "message_definitions" in d.parts


def test_xml_defines_our_messages_in_the_private_id_range() -> None:
    root = ET.parse(generate.XML_PATH).getroot()
    assert [e.text for e in root.findall("include")] == ["common.xml"]
    msgs = {e.get("name"): int(e.get("id")) for e in root.iter("message")}
    assert set(msgs) == {"MEDUSA_RANGE_PING", "MEDUSA_RANGE_REPLY", "MEDUSA_COORDINATION",
                         "MEDUSA_LEADER_FRAME"}
    assert all(43000 <= i <= 49999 for i in msgs.values())
    for e in root.iter("message"):
        assert e.find("description").text.strip()
        assert all(f.text.strip() for f in e.findall("field"))


def test_generated_module_is_a_normal_v2_dialect_with_common_messages() -> None:
    assert m.WIRE_PROTOCOL_VERSION == "2.0"
    assert m.DIALECT == "medusa"
    assert m.MAVLINK_MSG_ID_MEDUSA_RANGE_PING in m.mavlink_map
    assert m.MAVLINK_MSG_ID_MEDUSA_RANGE_REPLY in m.mavlink_map
    assert m.MAVLINK_MSG_ID_HEARTBEAT in m.mavlink_map  # common.xml is included


def test_ping_frame_is_14_bytes() -> None:
    frame = m.MAVLink_medusa_range_ping_message(target_system=2, seq=17).pack(_mav())
    assert len(frame) == 14
    assert frame[0] == 0xFD  # MAVLink 2 start marker


@pytest.mark.parametrize("heading", [1, 64, 128, 255])
def test_reply_frame_is_15_bytes(heading: int) -> None:
    frame = m.MAVLink_medusa_range_reply_message(3, 200, heading).pack(_mav(2))
    assert len(frame) == 15


def test_frames_never_exceed_15_bytes_and_trailing_zeros_are_truncated() -> None:
    mav = _mav(3)
    sizes = {
        len(m.MAVLink_medusa_range_reply_message(t, s, h).pack(mav))
        for t in (0, 1, 255)
        for s in (0, 1, 255)
        for h in (0, 1, 255)
    }
    assert max(sizes) == 15
    assert min(sizes) == 13  # all-zero payload keeps one byte
    assert len(m.MAVLink_medusa_range_reply_message(1, 5, 0).pack(mav)) == 14  # heading north


def test_message_ids_above_255_round_trip_through_pymavlink() -> None:
    tx, rx = _mav(2), _mav(1)
    frame = m.MAVLink_medusa_range_reply_message(1, 42, 77).pack(tx)
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    assert msgid == m.MAVLINK_MSG_ID_MEDUSA_RANGE_REPLY > 255
    (msg,) = rx.parse_buffer(frame)
    assert msg.get_msgId() == msgid
    assert (msg.target_system, msg.seq, msg.heading) == (1, 42, 77)
    assert msg.get_srcSystem() == 2

    ping = m.MAVLink_medusa_range_ping_message(3, 9).pack(_mav(1))
    (msg,) = _mav(3).parse_buffer(ping)
    assert msg.get_type() == "MEDUSA_RANGE_PING"
    assert (msg.target_system, msg.seq) == (3, 9)
