"""The emulated S2C modem, pure, on transcripts: AT bytes in (through the one grammar),
AT bytes out, two or three modems over the real SITL acoustic channel."""

from __future__ import annotations

import pytest

from medusa_onboard.links.modem.evologics import at
from sitl.emulator.clock import ModemClock
from sitl.emulator.fleet import ModemFleet
from sitl.emulator.modem import ModemSettings, S2CModem
from sitl.physics.channel import AcousticChannel, ChannelConfig

C = 1500.0
DT = 0.01  # [s] the bench's step
WRONG = b"ERROR WRONG FORMAT\r\n"


class Bench:
    """Modems 1..n at the given positions [m] over an ideal channel; bytes in, bytes out."""

    def __init__(self, positions: dict[int, tuple[float, float, float]],
                 clocks: dict[int, ModemClock] | None = None, command_only: bool = True,
                 **channel) -> None:
        cfg = ChannelConfig(sound_speed=C, processing_latency=0.05, **channel)
        self.channel = AcousticChannel(cfg, positions, seed=1)
        clocks = clocks or {}
        self.modems = {i: S2CModem(ModemSettings(address=i), clocks.get(i, ModemClock()),
                                   self.channel.airtime, command_only=command_only,
                                   data_mode=not command_only, ack_timeout=2.0,
                                   boot_time=3.0)
                       for i in positions}
        self.framers = {i: at.InputFramer() for i in positions}
        self.fleet = ModemFleet(self.channel, self.modems, positions)
        self.t = 0.0
        self.out: dict[int, list[tuple[float, bytes]]] = {i: [] for i in positions}

    def host(self, i: int, data: bytes) -> None:
        m, fr = self.modems[i], self.framers[i]
        fr.mode = "data" if m.data_mode else "command"
        dropped = sum(fr.dropped.values())
        for cmd in fr.feed(data):
            m.command(self.t, cmd)
        for _ in range(sum(fr.dropped.values()) - dropped):
            m.command(self.t, "dropped")
        self._collect(self.t)

    def run(self, until: float) -> None:
        while self.t < until - 1e-9:
            self.t = round(self.t + DT, 9)
            self._collect(self.t)

    def _collect(self, t: float) -> None:
        for i, items in self.fleet.step(t, DT).items():
            m = self.modems[i]
            self.out[i] += [(t, at.format_output(x, data_mode=m.data_mode)) for x in items]

    def lines(self, i: int) -> list[bytes]:
        got = [b for _, b in self.out[i]]
        self.out[i].clear()
        return got

    def items(self, i: int) -> list:
        fr = at.OutputFramer()
        fr.expect_value = True
        return fr.feed(b"".join(self.lines(i)))


def test_settings_are_set_and_read_back() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)})
    for cmd, want in [(b"AT?AL\n", b"1\r\n"), (b"AT!AL7\n", b"OK\r\n"), (b"AT?AL\n", b"7\r\n"),
                      (b"AT!CA1480\n", b"OK\r\n"), (b"AT?CA\n", b"1480\r\n"),
                      (b"AT!L2\n", b"OK\r\n"), (b"AT?L\n", b"2\r\n"),
                      (b"AT@ZX1\n", b"OK\r\n"), (b"AT?ZX\n", b"1\r\n"),
                      (b"AT!L7\n", WRONG), (b"AT!CA99\n", WRONG), (b"AT?QQ\n", WRONG),
                      (b"HELLO\n", WRONG)]:
        b.host(1, cmd)
        assert b.lines(1) == [want], cmd


def test_clock_read_has_the_offset_and_the_drift() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)},
              clocks={1: ModemClock(offset=123.456789, drift_ppm=40.0)})
    b.run(10.0)
    b.host(1, b"AT?CLOCK\n")
    (item,) = b.items(1)
    assert int(item.text) == round((123.456789 + 10.0 * (1 + 40e-6)) * 1e6)


def test_ims_starts_at_exactly_its_modem_time_and_ranges_on_modem_clocks() -> None:
    """Follower 1 pings at a modem time of its clock; leader 2 answers at RECVIMS + 0.4 s
    on its clock; the range from the two IMS stamps is the true 150 m but for what the
    clocks' drifts make of the exchange (60 ppm apart over 0.4 s: 2 cm), to the
    microsecond."""
    clocks = {1: ModemClock(offset=1000.0, drift_ppm=25.0),
              2: ModemClock(offset=37.5, drift_ppm=-35.0)}
    b = Bench({1: (0, 0, 0), 2: (90, 120, 0)}, clocks=clocks)
    b.host(1, b"AT@ZX1\n")
    b.host(2, b"AT@ZX1\n")
    b.lines(1), b.lines(2)
    b.run(1.0)
    t_tx = clocks[1].us(b.t) + 500_000  # half a second ahead on the follower's clock
    b.host(1, at.format_command(at.SendIms(2, b"ping-0123456789", t_tx)))
    assert b.lines(1) == [b"OK\r\n"]
    b.run(2.0)
    recv = [x for x in b.items(2) if isinstance(x, at.RecvIms)]
    assert len(recv) == 1 and recv[0].data == b"ping-0123456789" and recv[0].src == 1
    start_world = clocks[1].world_of_us(t_tx)
    assert at.reception_start_us(recv[0]) == clocks[2].us(start_world + 150.0 / C)
    turnaround_us = 400_000
    b.host(2, at.format_command(at.SendIms(1, b"reply", recv[0].timestamp_us + turnaround_us)))
    b.run(4.0)
    items = b.items(1)
    (sendend,) = [x for x in items if isinstance(x, at.SendEnd)]
    assert at.transmission_start_us(sendend) == t_tx
    (reply,) = [x for x in items if isinstance(x, at.RecvIms)]
    rng = C * ((reply.timestamp_us - t_tx) * 1e-6 - turnaround_us * 1e-6) / 2
    flight, r1, r2 = 150.0 / C, clocks[1].rate, clocks[2].rate
    want = C * ((2 * flight + 0.4 / r2) * r1 - 0.4) / 2
    assert rng == pytest.approx(want, abs=C * 2e-6) and want - 150.0 == pytest.approx(0.021,
                                                                                   abs=1e-3)


def test_ims_time_passed_is_an_error_and_nothing_is_sent() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, clocks={1: ModemClock(offset=50.0)})
    b.run(1.0)
    past = b.modems[1].clock.us(b.t) - 1000
    b.host(1, at.format_command(at.SendIms(2, b"late", past)))
    assert b.lines(1) == [b"ERROR IMS TIME PASSED\r\n"]
    b.run(2.0)
    assert b.lines(2) == [] and b.channel.stats.sent == 0


def test_busy_while_transmitting_then_accepted() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)})
    b.host(1, at.format_command(at.SendIm(2, bytes(40), "noack")))  # 0.64 s on the air
    b.run(0.1)
    b.host(1, at.format_command(at.SendIm(2, b"x", "noack")))
    assert b.lines(1) == [b"OK\r\n", b"BUSY TRANSMITTING\r\n"]
    b.run(0.8)
    b.host(1, at.format_command(at.SendIm(2, b"x", "noack")))
    assert b.lines(1) == [b"OK\r\n"]
    b.run(0.9)
    b.host(1, at.format_command(at.SendIms(2, b"y", b.modems[1].clock.us(b.t) + 900_000)))
    b.run(1.2)  # nothing on the air, but the IMS is scheduled: busy
    b.host(1, at.format_command(at.SendIm(2, b"z", "noack")))
    assert b.lines(1) == [b"OK\r\n", b"BUSY TRANSMITTING\r\n"]


def test_acknowledged_im_is_delivered_and_propagation_time_read() -> None:
    b = Bench({1: (0, 0, 0), 2: (300, 0, 0)})
    b.host(1, b"AT?T\n")
    assert b.lines(1) == [b"ERROR OUT OF CONTEXT\r\n"]
    b.host(1, at.format_command(at.SendIm(2, b"hello", "ack")))
    b.run(0.05)
    b.host(1, at.format_command(at.SendIm(2, b"again", "ack")))
    assert b.lines(1) == [b"OK\r\n", b"BUSY DELIVERING\r\n"]
    b.run(2.0)
    rx = [x for x in b.items(2) if isinstance(x, at.RecvIm)]
    assert [(x.src, x.dst, x.flag, x.data) for x in rx] == [(1, 2, "ack", b"hello")]
    assert b.lines(1) == [b"DELIVEREDIM,2\r\n"]
    b.host(1, b"AT?T\n")
    (ptime,) = b.items(1)
    assert int(ptime.text) == pytest.approx(200_000, abs=2)  # 300 m at 1500 m/s, one way


def test_acknowledged_im_to_nobody_fails_after_the_timeout() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)})
    b.host(1, at.format_command(at.SendIm(9, b"anyone?", "ack")))
    b.run(1.0)
    assert b.lines(1) == [b"OK\r\n"]
    assert b.modems[2].stats.not_for_us == 1 and b.lines(2) == []
    b.run(3.0)
    assert b.lines(1) == [b"FAILEDIM,9\r\n"]


def test_acknowledged_im_lost_in_the_channel_fails() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, loss_prob=1.0)
    b.host(1, at.format_command(at.SendIm(2, b"lost", "ack")))
    b.run(3.0)
    assert b.lines(1) == [b"OK\r\n", b"FAILEDIM,2\r\n"]


def test_broadcast_reaches_everyone_and_addressing_filters() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0), 3: (0, 150, 0)})
    b.host(1, at.format_command(at.SendIm(255, b"all", "noack")))
    b.run(1.0)
    b.host(1, at.format_command(at.SendIm(3, b"three", "noack")))
    b.run(2.0)
    got = {i: [x.data for x in b.items(i) if isinstance(x, at.RecvIm)] for i in (2, 3)}
    assert got == {2: [b"all"], 3: [b"all", b"three"]}


def test_extended_notifications_carry_the_modem_stamps() -> None:
    clocks = {1: ModemClock(offset=5.0), 2: ModemClock(offset=9.0)}
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, clocks=clocks)
    for i in (1, 2):
        b.host(i, b"AT@ZX1\n")
        b.lines(i)
    b.host(1, at.format_command(at.SendIm(2, bytes(10), "noack")))
    b.run(1.0)
    kinds = [type(x).__name__ for x in b.items(1)]
    assert kinds == ["Ok", "SendStart", "SendEnd"]
    items = b.items(2)
    assert [type(x).__name__ for x in items] == ["RecvStart", "RecvEnd", "RecvIm"]
    assert items[1].timestamp_us == clocks[2].us(0.1) and items[1].duration_us == 160_000
    assert items[2].integrity == 100 and items[2].rssi < 0


def test_payload_over_64_bytes_and_bad_commands_are_errors() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)})
    b.host(1, b"AT*SENDIM,65,2,noack," + bytes(65) + b"\n")
    assert b"ERROR WRONG FORMAT\r\n" in b.lines(1)
    b.host(1, at.format_command(at.SendIm(1, b"self", "noack")))  # to its own address
    assert b.lines(1) == [b"ERROR WRONG FORMAT\r\n"]
    b.host(1, at.format_command(at.SendPbm(2, b"pbm")))
    assert b.lines(1) == [b"ERROR NOT SUPPORTED\r\n"]


def test_data_mode_escapes_and_command_only() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, command_only=False)
    m = b.modems[1]
    assert m.data_mode
    b.host(1, b"+++AT?AL\n")
    assert b.lines(1) == [b"+++AT?AL:1:1\r\n"]
    b.host(1, b"raw burst bytes")
    assert m.stats.burst_dropped == len(b"raw burst bytes") and b.lines(1) == []
    b.host(1, b"+++ATC\n")
    assert b.lines(1) == [b"OK\r\n"] and not m.data_mode  # answered in the new mode
    b.host(1, b"ATO\n")
    assert b.lines(1) == [b"+++ATO:2:OK\r\n"] and m.data_mode
    only = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, command_only=True)
    only.host(1, b"ATO\n")
    assert only.lines(1) == [b"ERROR OUT OF CONTEXT\r\n"]


def test_reboot_restarts_the_clock_and_deafens_the_modem() -> None:
    b = Bench({1: (0, 0, 0), 2: (150, 0, 0)}, clocks={2: ModemClock(offset=777.0)})
    b.run(1.0)
    m2 = b.modems[2]
    b.host(2, b"AT!AL9\n")
    b.host(2, b"ATZ0\n")
    assert b.lines(2) == [b"OK\r\n", b"OK\r\n"] and m2.generation == 1
    b.host(2, b"AT?AL\n")
    assert b.lines(2) == []  # booting: nobody answers
    b.host(1, at.format_command(at.SendIm(2, b"during boot", "noack")))
    b.run(3.5)
    assert m2.stats.heard == 0 and b.lines(2) == []
    b.run(4.5)
    b.host(2, b"AT?AL\nAT?CLOCK\n")
    al, clock = b.items(2)
    assert al.text == "2"  # back to its power-up address
    assert int(clock.text) == round((b.t - 1.0) * 1e6)  # counting from the reboot
