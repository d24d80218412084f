"""The EvoLogics S2C driver against a scripted AT modem on real sockets.

The modem end (:class:`ScriptedModem`) is an asyncio TCP server on 127.0.0.1 (or the
master side of a real pty, for the serial transport) that reads the driver's commands
with the grammar's :class:`InputFramer` and answers as the S2C guide says: settings
written and read back, ``AT?CLOCK`` on its own clock (``time.monotonic()`` + 1000 s, in
microseconds), ``AT*SENDIMS`` answered ``OK`` and followed by ``SENDSTART`` / ``SENDEND``
at the modem time asked; and what a test scripts: BUSY storms, ERROR, OUT OF CONTEXT, a
setting that reads back wrong, notifications and bad lines pushed at will, a reboot.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import os
import socket
import time
import tty
from collections import deque
from collections.abc import AsyncIterator, Callable, Coroutine
from typing import Any

import pytest

from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import EvologicsModemConfig, parse_modem_config
from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics.driver import EvologicsModem
from medusa_onboard.links.modem.evologics.settings import ModemSettingsError
from medusa_onboard.links.modem.registry import make_driver

MODEM_EPOCH = 1000.0  # the scripted modem's clock: time.monotonic() + this [s]
AIRTIME_US = 50_000


def modem_now_us() -> int:
    return at.s_to_us(time.monotonic() + MODEM_EPOCH)


class ScriptedModem:
    """An S2C modem's AT interface as the tests script it (see the module docstring)."""

    def __init__(self, mode: str = "command") -> None:
        self.data_mode = mode == "data"
        self.settings = {"AL": "0", "CA": "1500", "L": "0", "ZX": "0"}
        self.stubborn: dict[str, str] = {}  # key -> the value it always reads back
        self.script: list[bytes] = []  # answers for the next SEND commands, in order
        self.commands: list[at.CommandItem] = []
        self.sent_ims: list[at.SendIms] = []
        self.sent_im: list[at.SendIm] = []
        self.ptime_us = 1333
        self.framer = at.InputFramer(mode)
        self.out: Callable[[bytes], None] = lambda b: None
        self.connections = 0
        self.silent = False  # hung: reads commands, answers none
        self.drop: Callable[[], None] = lambda: None

    def feed(self, data: bytes) -> None:
        for cmd in self.framer.feed(data):
            self.commands.append(cmd)
            if not self.silent:
                self._answer(cmd)

    def push(self, *items: at.OutputItem | bytes) -> None:
        """Write notifications (or raw bytes) now."""
        for i in items:
            self.out(i if isinstance(i, bytes) else at.format_output(i, data_mode=self.data_mode))

    def reply(self, cmd: at.CommandItem, answer: at.AnswerItem) -> None:
        """Answer ``cmd`` (in data mode the back escape names it)."""
        self.push(dataclasses.replace(answer, request=at.request_tag(cmd))
                  if self.data_mode else answer)

    def reboot(self) -> None:
        """Drop the connection; the settings come back at their power-on values."""
        self.settings = {"AL": "0", "CA": "1500", "L": "0", "ZX": "0"}
        self.framer.clear()
        self.drop()

    def _answer(self, cmd: at.CommandItem) -> None:
        if isinstance(cmd, at.Write):
            self.settings[cmd.key] = cmd.value
            self.reply(cmd, at.Ok())
        elif isinstance(cmd, at.Read):
            value = {"CLOCK": str(modem_now_us()), "T": str(self.ptime_us)}.get(
                cmd.key, self.stubborn.get(cmd.key, self.settings.get(cmd.key, "0")))
            self.reply(cmd, at.Value(value))
        elif isinstance(cmd, at.SendIms | at.SendIm) and self.script:
            self.out(self.script.pop(0))
        elif isinstance(cmd, at.SendIms):
            self.sent_ims.append(cmd)
            self.reply(cmd, at.Ok())
            usec = modem_now_us() if cmd.usec is None else cmd.usec
            delay = max(0.0, at.us_to_s(usec - modem_now_us()))
            loop = asyncio.get_running_loop()
            loop.call_later(delay, self.push, at.SendStart(cmd.dst, "ims", AIRTIME_US, 0))
            loop.call_later(delay + at.us_to_s(AIRTIME_US), self.push,
                            at.SendEnd(cmd.dst, "ims", usec, AIRTIME_US))
        elif isinstance(cmd, at.SendIm):
            self.sent_im.append(cmd)
            self.reply(cmd, at.Ok())
            if cmd.flag == "ack":
                asyncio.get_running_loop().call_later(
                    0.05, self.push, at.ImReport("DELIVERED", "IM", cmd.dst))
        else:
            self.reply(cmd, at.Error("WRONG FORMAT"))

    async def serve_tcp(self) -> tuple[asyncio.Server, int]:
        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            self.connections += 1
            self.out = writer.write
            self.drop = writer.close
            while data := await reader.read(4096):
                self.feed(data)
            writer.close()

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        return server, server.sockets[0].getsockname()[1]


def cfg_for(port: int, **kw: Any) -> EvologicsModemConfig:
    return EvologicsModemConfig(
        host="127.0.0.1", port=port, local_address=2, sound_speed=1480, source_level=2,
        ims_lead=0.1, command_timeout=0.5, busy_delay=0.02, reopen_initial=0.05,
        reopen_max=0.2, clock_period=0.2, **kw)


def run(coro: Coroutine[Any, Any, Any], timeout: float = 20.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))


async def until(cond: Callable[[], Any], timeout: float = 5.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "condition not met in time"
        await asyncio.sleep(0.005)


@contextlib.asynccontextmanager
async def connected(modem: ScriptedModem, **kw: Any) -> AsyncIterator[EvologicsModem]:
    """A driver opened on ``modem`` (TCP on 127.0.0.1), closed after the block."""
    server, port = await modem.serve_tcp()
    drv = EvologicsModem(cfg_for(port, **kw), MonotonicClock())
    try:
        await drv.open()
        yield drv
    finally:
        await drv.close()
        server.close()


# ----------------------------------------------------------------------- set-up
def test_the_driver_sets_and_reads_back_what_ranging_needs() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            assert drv.report().up
            assert modem.settings == {"AL": "2", "CA": "1480", "L": "2", "ZX": "1"}
            assert modem.commands[:8] == [
                at.Write("AL", "2"), at.Read("AL"), at.Write("CA", "1480"), at.Read("CA"),
                at.Write("L", "2"), at.Read("L"), at.Write("ZX", "1", "@"), at.Read("ZX")]
            assert modem.commands[8] == at.Read("CLOCK")
            rep = drv.report()
            offset = rep.clock_offset
            assert offset is not None and abs(offset - (MODEM_EPOCH + drv.clock._t0)) < 0.05  # type: ignore[attr-defined]

    run(body())


def test_a_setting_read_back_wrong_is_refused_with_its_name_and_values() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        modem.stubborn["CA"] = "1450"
        with pytest.raises(ModemSettingsError) as e:
            async with connected(modem):
                pass
        msg = str(e.value)
        assert "sound speed" in msg and "AT!CA1480" in msg and "'1450'" in msg
        assert "127.0.0.1" in msg

    run(body())


def test_config_keys_are_checked_and_the_registry_makes_the_driver() -> None:
    cfg = parse_modem_config({"kind": "evologics", "local_address": 3})
    assert isinstance(cfg, EvologicsModemConfig) and cfg.port == 9200 and cfg.eol == b"\n"
    assert isinstance(make_driver(cfg, MonotonicClock(), 3), EvologicsModem)
    for bad in ({"kind": "evologics"}, {"kind": "evologics", "local_address": 0},
                {"kind": "evologics", "local_address": 1, "ims_lead": 0.05},
                {"kind": "evologics", "local_address": 1, "timing": "gps"}):
        with pytest.raises(ValueError):
            parse_modem_config(bad)


# ------------------------------------------------------------------- transmit
def test_an_ims_at_a_modem_time_starts_exactly_then() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            cmap = drv.clock_map
            t_modem = cmap.to_modem(drv.clock.now()) + 0.3
            built: list[tuple[float, ...]] = []

            def build(*t: float) -> bytes:
                built.append(t)
                return b"ping\r\n,1"

            await drv.send(0.0, build, t_send_modem=t_modem)
            await until(lambda: drv.counts["ims_on_time"] == 1)
            assert modem.sent_ims == [at.SendIms(255, b"ping\r\n,1", at.s_to_us(t_modem))]
            ((t_tx, t_tx_modem),) = built
            assert t_tx_modem == t_modem and t_tx == pytest.approx(cmap.to_host(t_modem), abs=5e-3)
            # the SENDEND came at T, and the modem clock is past it
            assert at.us_to_s(modem_now_us()) > t_modem
            rep = drv.report()
            assert rep.packets_out == 1 and rep.tx_dropped == 0

    run(body())


def test_without_a_modem_time_the_ims_goes_at_t_send_but_not_before_now_plus_lead() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            now = drv.clock.now()
            await drv.send(now + 0.25, lambda t, tm: b"a")
            await drv.send(now - 1.0, lambda t, tm: b"b")  # already late: now + lead
            await until(lambda: len(modem.sent_ims) == 2)
            by_data = {c.data: c.usec for c in modem.sent_ims}
            cmap = drv.clock_map
            assert by_data[b"a"] == pytest.approx(at.s_to_us(cmap.to_modem(now + 0.25)), abs=2)
            late = at.us_to_s(by_data[b"b"])
            assert cmap.to_modem(now) + 0.1 <= late <= cmap.to_modem(now) + 0.3

    run(body())


def test_a_busy_storm_is_retried_a_bounded_number_of_times_then_dropped() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem, busy_retries=2) as drv:
            modem.script = [b"BUSY BACKOFF STATE\r\n"] * 3
            t = drv.clock.now()
            await drv.send(t, lambda *a: b"x")
            await until(lambda: drv.report().tx_dropped == 1)
            c = drv.report().counters
            assert c["busy"] == 3 and c["busy_dropped"] == 1 and not modem.sent_ims
            modem.script = [b"BUSY BACKOFF STATE\r\n"]  # one BUSY, then it goes through
            await drv.send(drv.clock.now(), lambda *a: b"y")
            await until(lambda: len(modem.sent_ims) == 1)
            assert drv.report().counters["busy"] == 4 and drv.report().tx_dropped == 1

    run(body())


def test_error_and_out_of_context_drop_the_transmission_and_are_counted() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            modem.script = [b"ERROR WRONG FORMAT\r\n", b"OUT OF CONTEXT\r\n"]
            await drv.send(drv.clock.now(), lambda *a: b"1")
            await drv.send(drv.clock.now(), lambda *a: b"2")
            await until(lambda: drv.report().tx_dropped == 2)
            c = drv.report().counters
            assert c["errors"] == 1 and c["out_of_context"] == 1
            assert "ERROR" in str(drv.report().last_error)

    run(body())


def test_an_expired_ims_is_a_dropped_transmission() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            modem.push(at.ImReport("EXPIRED", "IMS", 255))
            await until(lambda: drv.report().tx_dropped == 1)
            assert drv.report().counters["expiredims"] == 1

    run(body())


# -------------------------------------------------------------------- receive
def test_a_recvims_becomes_a_packet_dated_by_its_modem_reception_start() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            start_us = modem_now_us() - 80_000
            modem.push(b"garbage line\r\n", b"RECVIMS,3,1,2\r\n",
                       at.RecvIms(1, 2, start_us, 60_000, -48, 177, 0.1, b"a\r\n"))
            pkts: list = []
            await until(lambda: pkts.extend(drv.ready()) or pkts)
            (p,) = pkts
            assert p.data == b"a\r\n" and p.t_rx_modem == at.us_to_s(start_us)
            assert p.t_rx_start == pytest.approx(drv.clock_map.to_host(p.t_rx_modem))
            assert p.t_rx_start < p.t_available
            rep = drv.report()
            assert rep.rssi == -48 and rep.integrity == 177
            assert rep.counters["bad_lines"] == 2 and rep.counters["bad_line_bad_header"] == 1

    run(body())


def test_host_timing_sends_plain_ims_and_cross_checks_the_propagation_time() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem, timing="host", destination=3) as drv:
            assert drv.modem_clock is False and EvologicsModem.modem_clock is True
            await drv.send(drv.clock.now(), lambda t: b"hello")
            await until(lambda: drv.report().propagation_us == 1333)
            assert modem.sent_im == [at.SendIm(3, b"hello", "ack")]
            t_end = drv.clock.now()
            modem.push(at.RecvIm(3, 2, "noack", 40_000, -50, 100, 0.0, b"p"))
            pkts: list = []
            await until(lambda: pkts.extend(drv.ready()) or pkts)
            assert pkts[0].t_rx_modem is None
            assert pkts[0].t_rx_start == pytest.approx(pkts[0].t_available - 0.04)
            assert pkts[0].t_available >= t_end
            modem.push(at.ImReport("FAILED", "IM", 3))  # an acknowledged IM not delivered
            await until(lambda: drv.report().counters.get("failedim") == 1)
            assert drv.report().counters["deliveredim"] == 1

    run(body())


# ------------------------------------------------------------------ reconnect
def test_a_modem_reboot_mid_run_is_reconnected_reconfigured_and_sent_to_again() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            modem.reboot()
            await until(lambda: not drv.report().up)
            await drv.send(drv.clock.now(), lambda *a: b"lost")  # while down: dropped
            await until(lambda: drv.report().up and drv.report().reopens == 1)
            assert modem.connections == 2
            assert modem.settings == {"AL": "2", "CA": "1480", "L": "2", "ZX": "1"}
            await drv.send(drv.clock.now(), lambda *a: b"again")
            await until(lambda: any(c.data == b"again" for c in modem.sent_ims))
            assert drv.report().tx_dropped == 1

    run(body())


def test_drain_reads_what_is_in_the_socket_without_the_event_loop() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            tr = drv._transport
            assert tr is not None
            asyncio.get_running_loop().remove_reader(tr._sock.fileno())  # type: ignore[attr-defined]
            modem.push(at.RecvIms(1, 2, modem_now_us(), 1000, -40, 10, 0.0, b"z"))
            await asyncio.sleep(0.05)
            assert drv.ready() == []
            assert drv.drain() >= 1
            assert [p.data for p in drv.ready()] == [b"z"]

    run(body())


# --------------------------------------------------------------------- serial
def test_the_serial_transport_over_a_real_pty() -> None:
    async def body() -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        modem = ScriptedModem()
        modem.out = lambda b: os.write(master, b)
        loop = asyncio.get_running_loop()
        loop.add_reader(master, lambda: modem.feed(os.read(master, 4096)))
        cfg = EvologicsModemConfig(transport="serial", serial_port=os.ttyname(slave),
                                   local_address=4, ims_lead=0.1, command_timeout=1.0)
        assert cfg.eol == b"\r"
        drv = EvologicsModem(cfg, MonotonicClock())
        try:
            await drv.open()
            assert drv.report().up and modem.settings["AL"] == "4"
            modem.push(at.RecvIms(1, 4, modem_now_us(), 2000, -40, 10, 0.0, b"s\r\n"))
            pkts: list = []
            await until(lambda: pkts.extend(drv.ready()) or pkts)
            assert pkts[0].data == b"s\r\n" and pkts[0].t_rx_modem is not None
        finally:
            await drv.close()
            loop.remove_reader(master)
            os.close(master)
            os.close(slave)

    run(body())


def test_data_mode_commands_go_escaped_and_answers_come_in_back_escapes() -> None:
    async def body() -> None:
        modem = ScriptedModem("data")
        async with connected(modem, mode="data") as drv:
            assert drv.report().up and modem.settings["CA"] == "1480"
            modem.push(b"burst bytes", at.RecvIms(1, 2, modem_now_us(), 1000, -40, 10, 0.0, b"d"))
            pkts: list = []
            await until(lambda: pkts.extend(drv.ready()) or pkts)
            assert pkts[0].data == b"d"
            await drv.send(drv.clock.now(), lambda *a: b"x")
            await until(lambda: len(modem.sent_ims) == 1)
            c = drv.report().counters
            assert c["raw_bytes"] == len(b"burst bytes") and c.get("unexpected_answers", 0) == 0

    run(body())


def test_a_due_transmission_is_built_and_written_before_send_returns() -> None:
    """Lockstep SITL: the frame that hands a transmission over also puts its command on
    the wire, whatever the event loop runs next."""
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            built: list[float] = []
            await drv.send(drv.clock.now(), lambda t, tm: built.append(tm) or b"now")
            cur = drv.session._current  # what is on the wire, waiting for its answer
            assert built and cur is not None and isinstance(cur.cmd, at.SendIms)
            assert cur.cmd.data == b"now" and cur.cmd.usec == at.s_to_us(built[0])
            later = drv.clock.now() + 5.0
            await drv.send(later, lambda t, tm: b"later")  # not due: waits in a task
            assert drv.session._queue == deque() and len(built) == 1
            await until(lambda: len(modem.sent_ims) == 1)

    run(body())


def test_a_modem_still_booting_at_start_is_waited_for_connect_timeout() -> None:
    async def body() -> None:
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        modem = ScriptedModem()

        async def boot_late() -> asyncio.Server:
            await asyncio.sleep(0.3)

            async def client(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
                modem.out = w.write
                while data := await r.read(4096):
                    modem.feed(data)

            return await asyncio.start_server(client, "127.0.0.1", port)

        booting = asyncio.ensure_future(boot_late())
        drv = EvologicsModem(cfg_for(port, connect_timeout=2.0), MonotonicClock())
        await drv.open()
        server = await booting
        assert drv.report().up and modem.settings["AL"] == "2"
        assert drv.report().errors >= 1  # the refused connects, counted
        await drv.close()
        server.close()

    run(body())


def test_a_modem_that_stops_answering_is_reconnected() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            modem.silent = True  # the TCP connection stays open
            await until(lambda: not drv.report().up, timeout=10.0)
            modem.silent = False
            await until(lambda: drv.report().up and drv.report().reopens == 1, timeout=10.0)
            c = drv.report().counters
            assert c["clock_read_failed"] >= 3 and c["timeouts"] >= 3
            assert modem.connections == 2

    run(body())


def test_a_recvim_takes_the_recvend_before_it_and_a_late_sendend_is_counted() -> None:
    async def body() -> None:
        modem = ScriptedModem()
        async with connected(modem) as drv:
            start_us = modem_now_us() - 90_000
            modem.push(at.RecvEnd(start_us, 70_000, -55, 150),
                       at.RecvIm(1, 2, "noack", 70_000, -55, 150, 0.0, b"im"),
                       at.RecvIm(1, 2, "noack", 30_000, -55, 150, 0.0, b"alone"))
            pkts: list = []
            await until(lambda: pkts.extend(drv.ready()) or len(pkts) == 2)
            assert pkts[0].t_rx_modem == at.us_to_s(start_us)
            assert pkts[1].t_rx_modem is None  # no RECVEND of its own: dated on arrival
            assert pkts[1].t_rx_start == pytest.approx(pkts[1].t_available - 0.03)
            modem.push(at.SendEnd(255, "ims", modem_now_us(), 1000))  # no IMS asked then
            await until(lambda: drv.counts["ims_off_time"] == 1)

    run(body())
