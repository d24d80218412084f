"""One emulated S2C modem as a lockstep process of ``medusa-sitl run``.

    python -m sitl.emulator.lockstep MISSION.toml --sysid N --world-port P --tcp-port Q
        [--pty PATH] [--data-mode]

It serves AT commands on ``127.0.0.1:Q`` (and on a pty linked at PATH) to the vehicle's
daemon, and joins the world's acoustic link at ``127.0.0.1:P`` as vehicle N's modem
(:mod:`sitl.emulator.wire`: a hello with the run's token, then ticks and collects):

* TICK ``t``: the reboots of ``[sitl.evologics] reboot_at`` due by ``t`` happen, the
  deliveries that came before it are heard (at ``t``: the modem learns of a reception
  when the world delivers it, and an acknowledgement it owes starts then), every line
  due by ``t`` goes to the host, then the ack (the world then sends the daemons their
  sensors: their driver's ``drain()`` reads these lines first);
* COLLECT ``t``: what the host wrote during its frame and is still unread is read and
  answered (at ``t``), every transmission starting before ``t_next`` goes to the world,
  then the ack.

Before the first COLLECT (the daemons configure their modems before their first answer)
the host's commands are answered as they come, at 0; from then on only at a COLLECT, on
its frame's time, and the answers go out then: the daemon, waiting for its next sensors
(which come after the next TICK), reads them on that frame's time too. What is read, and
when, and what the host sees of it, then depend only on the frames: a command the daemon
writes in its frame is the modem's at that frame; one it writes on reading an answer
between two frames (a queued command) at the next. A reboot drops the TCP
connection and closes the port for the boot time (the driver reconnects). Prints ``ready
<port>`` once listening (``--tcp-port 0``: an ephemeral port). Exit: 0 on SIGTERM /
SIGINT, 2 for a bad mission or argument. Counters on stderr at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import select
import signal
import sys
from pathlib import Path

from medusa_onboard.common.config import ConfigError
from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.modem.simulated import RX_HEADER, TX_HEADER
from medusa_onboard.links.run_token import run_token
from sitl.emulator import wire
from sitl.emulator.host import GUARD_TIME, HostPort
from sitl.emulator.modem import S2CModem
from sitl.emulator.setup import modem_for
from sitl.mission import load_mission

HELLO_PERIOD = 0.5  # [s, wall] between hellos until the world answers


class Stop(Exception):
    """SIGTERM / SIGINT."""


class LockstepModem:
    """The process's state: one modem, its host port, its world link."""

    def __init__(self, modem: S2CModem, host: HostPort, sysid: int, world_port: int,
                 reboots: list[float]) -> None:
        self.modem = modem
        self.host = host
        self.sysid = sysid
        self.reboots = sorted(reboots)
        self.udp = DatagramEndpoint(("127.0.0.1", 0), name="modem emulator",
                                    peer=("127.0.0.1", world_port)).open()
        self.hello = wire.emu_hello(sysid, run_token())
        self.welcomed = False
        self.started = False  # a first COLLECT came: commands at COLLECTs only from now
        self.t = 0.0
        self.generation = modem.generation
        self.delivered = 0
        self.heard: list[tuple[float, bytes]] = []  # deliveries of the coming TICK

    def run(self) -> None:
        while True:
            readers = [self.udp.fileno()]
            # once started, the host's bytes wait for the next COLLECT
            readers += self.host.listener() if self.started else self.host.readers()
            ready, writable, _ = select.select(readers, self.host.writers(), [],
                                               None if self.welcomed else HELLO_PERIOD)
            if not self.welcomed:
                self.udp.send(self.hello)
            if writable:
                self.host.flush()
            if self.udp.fileno() in ready:
                self._from_world()
            if any(fd != self.udp.fileno() for fd in ready):
                if self.started:
                    self.host.accept()
                else:
                    self._host(self.t)

    def _from_world(self) -> None:
        for data, _ in self.udp.datagrams():
            ph = wire.parse_phase(data)
            if ph is not None:
                which, seq, t, t_next = ph
                self.t = t
                if which == wire.TICK:
                    self._tick(t)
                else:
                    self._collect(t, t_next)
                # before the first COLLECT commands are answered as they come: the
                # daemons configure their modems before their first answer
                self.started |= which == wire.COLLECT
                self.udp.send(wire.ack(self.sysid, which, seq))
            elif len(data) == RX_HEADER.size:
                self.welcomed = True
            elif len(data) > RX_HEADER.size:
                t_rx_start, t_deliver = RX_HEADER.unpack_from(data)
                if math.isfinite(t_rx_start) and math.isfinite(t_deliver):
                    self.delivered += 1
                    self.heard.append((t_rx_start, data[RX_HEADER.size:]))

    def _tick(self, t: float) -> None:
        """The frame at ``t``: reboots due, the deliveries that came before the TICK
        (heard now: an ack answers from this frame), then every line due."""
        while self.reboots and self.reboots[0] <= t:
            self.modem.reboot(self.reboots.pop(0))
        for t_rx_start, frame in self.heard:
            self.modem.heard(t, t_rx_start, frame)
        self.heard.clear()
        self._write(t)

    def _collect(self, t: float, t_next: float) -> None:
        self._host(t)
        for start, frame in self.modem.transmissions(t_next - 1e-9):
            self.udp.send(TX_HEADER.pack(self.sysid, start) + frame)

    def _host(self, t: float) -> None:
        self.host.feed(t, self.modem, GUARD_TIME)
        self._write(t)

    def _write(self, t: float) -> None:
        """Every line due by ``t`` to the host; after a reboot the host is dropped and the
        port closed until the modem is up again."""
        out = self.modem.output(t)
        if not self.modem.booting(t):
            self.host.listen()  # (again, once back from a reboot)
        self.host.write(out, self.modem.data_mode)
        if self.modem.generation != self.generation:
            self.generation = self.modem.generation
            self.host.close_listener()

    def report(self) -> dict:
        return {"sysid": self.sysid, "modem": vars(self.modem.stats),
                "host": vars(self.host.stats), "deliveries": self.delivered,
                "clock_us_at_end": self.modem.clock.us(self.t)}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl.emulator.lockstep",
                                description=__doc__.split("\n")[0])
    p.add_argument("mission")
    p.add_argument("--sysid", type=int, required=True)
    p.add_argument("--world-port", type=int, required=True)
    p.add_argument("--tcp-port", type=int, required=True)
    p.add_argument("--pty", default=None, help="also serve the modem on a pty linked here")
    p.add_argument("--data-mode", action="store_true",
                   help="start in data mode (commands escaped with +++), as a real S2C "
                   "powers up; default command mode")
    return p


def _stop(signum: int, frame: object) -> None:
    raise Stop


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        m = load_mission(args.mission).mission
    except ConfigError as e:
        print(f"modem emulator: configuration error: {e}", file=sys.stderr)
        return 2
    modem = modem_for(m, args.sysid, data_mode=args.data_mode)
    try:
        host = HostPort(args.tcp_port, None if args.pty is None else Path(args.pty))
    except OSError as e:
        print(f"modem emulator {args.sysid}: cannot listen on 127.0.0.1:{args.tcp_port}: {e}",
              file=sys.stderr)
        return 2
    shell = LockstepModem(modem, host, args.sysid, args.world_port,
                          m.sitl.evologics.reboot_at.get(args.sysid, []))
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"ready {host.port}", flush=True)
    try:
        shell.run()
    except Stop:
        pass
    finally:
        host.close()
        print(json.dumps(shell.report()), file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
