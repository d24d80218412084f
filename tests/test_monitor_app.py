"""The dashboard headless (textual's test pilot): what it shows, and the command keys, their
confirmation and the signed frames they send."""

from __future__ import annotations

import asyncio
import hashlib
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import read_key_file, vehicle_key_path
from medusa_onboard.monitor import cli
from medusa_onboard.monitor.app import MonitorApp
from medusa_onboard.monitor.commands import COMMANDS, CommandSigner
from medusa_onboard.monitor.fleet import FleetModel

SIZE = (170, 42)


class FakeSource:
    """A source that gives the three vehicles' HEARTBEATs once and keeps what is sent."""

    replay = False
    description = "test"
    malformed = 0

    def __init__(self) -> None:
        self.sent: list[bytes] = []
        self.t = 1_700_000_000.0
        self._todo = []
        for sysid, kind, mode in ((1, 12, 3), (2, 11, 2), (3, 11, 2)):
            mav = mavlink.MAVLink(None, sysid, 1)
            frame = mav.heartbeat_encode(kind, 8, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                         mode, 4).pack(mav)
            self._todo.append((self.t, mavlink.MAVLink(None).decode(bytearray(frame))))

    def poll(self) -> list:
        out, self._todo = self._todo, []
        return out

    def now(self) -> float:
        return self.t

    def send(self, frame: bytes) -> bool:
        self.sent.append(frame)
        return True

    def send_command(self, sysid: int, frame: bytes) -> str | None:
        self.sent.append(frame)
        return None

    def trust(self, sysid: int) -> str:
        return "signed"

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def _keyed_app(tmp_path: Path) -> tuple[Path, FakeSource, MonitorApp]:
    """A monitor app on a fake source, with fresh keys made by ``keygen`` in ``tmp_path``."""
    keys = tmp_path / "keys"
    assert cli.main(["keygen", "--out", str(keys)]) == 0
    source = FakeSource()
    return keys, source, MonitorApp(source, FleetModel(), CommandSigner(keys))


def _text(app: MonitorApp) -> str:
    app.refresh_view()
    return "\n".join(str(app.query_one(w).render()) for w in ("#status", "#vehicles",
                                                                "#formation"))


def test_set_d_on_all_vehicles_asks_d_then_confirmation_and_sends_signed(
        tmp_path: Path) -> None:
    keys, source, app = _keyed_app(tmp_path)

    async def drive() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.3)
            text = _text(app)
            assert "target: vehicle 1 " in text and "in_formation" in text
            assert text.count("following") == 2
            await pilot.press("down")
            assert "target: vehicle 2 " in _text(app)
            await pilot.press("t")
            assert "target: ALL vehicles" in _text(app)
            await pilot.press("d")
            await pilot.pause(0.2)
            await pilot.press("1", "5", ".", "5", "enter")
            await pilot.pause(0.2)
            assert source.sent == []  # not before the confirmation
            await pilot.press("y")
            await pilot.pause(0.2)
            await pilot.press("t", "x")  # abort on the selected one (2), then refused: "n"
            await pilot.pause(0.2)
            await pilot.press("n")
            await pilot.pause(0.2)

    asyncio.run(drive())
    reader = mavlink.MAVLink(None)
    msgs = [reader.decode(bytearray(f)) for f in source.sent]
    assert [(m.target_system, m.command, m.param1) for m in msgs] == [
        (i, COMMANDS["set_d"].command, 15.5) for i in (1, 2, 3)]
    for f, m in zip(source.sent, msgs, strict=True):
        key = read_key_file(vehicle_key_path(keys, m.target_system))
        assert hashlib.sha256(key + f[:-6]).digest()[:6] == f[-6:]


def test_without_keys_commands_are_unavailable_and_nothing_is_sent() -> None:
    source = FakeSource()
    app = MonitorApp(source, FleetModel(), CommandSigner(None))

    async def drive() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.3)
            assert "commands unavailable (no --keys)" in _text(app)
            await pilot.press("h")
            await pilot.pause(0.2)
            await pilot.press("y")
            await pilot.pause(0.2)

    asyncio.run(drive())
    assert source.sent == []


def test_the_view_refreshes_while_a_confirmation_is_on_top(tmp_path: Path) -> None:
    """The periodic refresh runs while the hold's confirmation is shown (it looked for its
    widgets on the modal screen and crashed the app); the log still gets new entries."""
    _, source, app = _keyed_app(tmp_path)

    async def drive() -> None:
        async with app.run_test(size=SIZE) as pilot:
            await pilot.pause(0.3)
            await pilot.press("h")
            await pilot.pause(0.1)
            assert len(app.screen_stack) == 2  # the confirmation on top
            seen = app._log_seen
            mav = mavlink.MAVLink(None, 1, 1)
            frame = mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"while confirming").pack(mav)
            app.model.update(mavlink.MAVLink(None).decode(bytearray(frame)), source.t)
            app.refresh_view()
            assert app._log_seen == seen + 1
            await pilot.press("n")
            await pilot.pause(0.1)
            assert len(app.screen_stack) == 1

    asyncio.run(drive())
    assert source.sent == []
