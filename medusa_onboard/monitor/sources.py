"""Where the monitor's messages come from: a live MAVLink connection or a recorded ``.tlog``.

Both give :meth:`poll` -> [(receive time [s, Unix], message)] and :meth:`now` (the time
alerts are judged at), so the dashboard is the same for both.

:class:`LiveSource` opens a pymavlink ``mavutil`` connection string (``udpin:0.0.0.0:14550``,
``udpout:HOST:PORT``, ``tcp:HOST:PORT``, a serial device...) and uses it for bytes only: the
frames are split by the resynchronising
:class:`~medusa_onboard.links.vehicle.base.MavParser` (each UDP datagram on its own) and
decoded with the ``medusa`` dialect, so nothing needs installing into pymavlink; malformed
bytes are counted and dropped. Every frame received is appended to the ``.tlog`` with its
receive time, the file flushed at least once a second. Every frame first passes the
:class:`~medusa_onboard.monitor.trust.TelemetryGate` (verified with the vehicle's key when
``--keys`` has it; refused frames are neither shown nor recorded). A HEARTBEAT of the ground
station (MAV_TYPE_GCS) goes out every second. On a ``udpin`` connection nothing goes to
"every address heard from": a command goes only to the address of its vehicle's latest
verified frame (:meth:`LiveSource.send_command`), the HEARTBEAT to the vehicles' addresses;
on any other connection (``udpout``, ``tcp``, serial) to the configured peer.

:class:`ReplaySource` plays a ``.tlog`` at ``speed`` times the pace it was recorded at.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.tlog import TlogStats, TlogWriter, read_tlog
from medusa_onboard.links.vehicle.base import MavParser
from medusa_onboard.monitor.commands import GCS_COMPID, GCS_SYSID, gcs_heartbeat
from medusa_onboard.monitor.trust import TelemetryGate

Message = mavlink.MAVLink_message
FLUSH_PERIOD = 1.0  # s of wall time between .tlog flushes
HEARTBEAT_PERIOD = 1.0  # s between the ground station's HEARTBEATs
MAX_READS = 500  # datagrams read per poll at most (the dashboard stays responsive)


class LiveSource:
    """A live connection (see the module docstring). ``tlog``: the file to record to
    (None: no recording). Raises OSError naming the connection or the file that cannot
    open."""

    replay = False

    def __init__(self, connection: str, tlog: Path | None, *,
                 gate: TelemetryGate | None = None,
                 clock: Callable[[], float] = time.time) -> None:
        from pymavlink import mavutil

        self.connection = connection
        self._clock = clock
        self.gate = gate or TelemetryGate(None, clock)
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=GCS_SYSID,
                                                   source_component=GCS_COMPID)
        except (OSError, ValueError) as e:
            raise OSError(f"cannot open {connection}: {e}") from None
        self._datagrams = isinstance(self.conn, mavutil.mavudp)
        self._server = self._datagrams and bool(self.conn.udp_server)  # udpin: many peers
        self.parser = MavParser()
        self.tlog_path = tlog
        try:
            self.tlog = TlogWriter(tlog) if tlog is not None else None
        except OSError as e:
            self.conn.close()
            raise OSError(f"--tlog {tlog}: {e}") from None
        self._mav = mavlink.MAVLink(None, GCS_SYSID, GCS_COMPID)
        self._next_flush = clock() + FLUSH_PERIOD
        self._next_heartbeat = 0.0
        self.frames_in = 0
        self.frames_out = 0
        self.send_errors = 0
        self.refused = 0  # frames the gate refused (not shown, not recorded)
        self._greeted: set[tuple[str, int]] = set()  # vehicle addresses sent a HEARTBEAT

    @property
    def description(self) -> str:
        return self.connection

    @property
    def malformed(self) -> int:
        st = self.parser.stats
        return st.bad_frames + st.garbage_runs

    def now(self) -> float:
        return self._clock()

    def poll(self) -> list[tuple[float, Message]]:
        """Every message waiting (non-blocking, at most :data:`MAX_READS` reads); also
        sends the HEARTBEAT and flushes the .tlog when due. Never raises on bad bytes."""
        out: list[tuple[float, Message]] = []
        for _ in range(MAX_READS):
            try:
                if self._server:  # our own recvfrom: the sender's address is the point
                    data, addr = self.conn.port.recvfrom(65535)
                    addr = (str(addr[0]), int(addr[1]))
                else:
                    data, addr = self.conn.recv(4096), None
            except OSError:  # BlockingIOError: nothing more waiting
                break
            if not data:
                break
            t = self._clock()
            data = data.encode("latin-1") if isinstance(data, str) else bytes(data)
            msgs = (self.parser.parse_packet(data) if self._datagrams
                    else self.parser.feed(data))
            for m in msgs:
                self.frames_in += 1
                if not self.gate.admit(bytes(m.get_msgbuf()), m.get_srcSystem(), addr):
                    self.refused += 1
                    continue
                if self.tlog is not None:
                    self.tlog.write(m.get_msgbuf(), int(t * 1e6))
                out.append((t, m))
        now = self._clock()
        self._heartbeat(now)
        if now >= self._next_flush:
            self.flush()
        return out

    def _heartbeat(self, now: float) -> None:
        """The ground station's HEARTBEAT when due; on ``udpin`` to each vehicle's address,
        at once to one heard for the first time."""
        due = now >= self._next_heartbeat
        if not self._server:
            if due:
                self._next_heartbeat = now + HEARTBEAT_PERIOD
                self.send(gcs_heartbeat(self._mav))
            return
        known = self._addresses()
        to = known if due else known - self._greeted
        if due:
            self._next_heartbeat = now + HEARTBEAT_PERIOD
        if to:
            hb = gcs_heartbeat(self._mav)
            for a in to:
                self._sendto(hb, a)
            self._greeted |= to

    def send(self, frame: bytes) -> bool:
        """Write one frame to the connection (on ``udpin``: to each vehicle's address;
        commands use :meth:`send_command`); False (counted) if it could not go."""
        if self._server:
            to = self._addresses()
            return bool(to) and all([self._sendto(frame, a) for a in to])
        try:
            self.conn.write(frame)
        except OSError:
            self.send_errors += 1
            return False
        self.frames_out += 1
        return True

    def _addresses(self) -> set[tuple[str, int]]:
        return {t.address for t in self.gate.vehicles.values() if t.address is not None}

    def _sendto(self, frame: bytes, addr: tuple[str, int]) -> bool:
        try:
            self.conn.port.sendto(frame, addr)
        except OSError:
            self.send_errors += 1
            return False
        self.frames_out += 1
        return True

    def send_command(self, sysid: int, frame: bytes) -> str | None:
        """Send vehicle ``sysid``'s command ``frame`` to that vehicle only (see the module
        docstring); None when it went, else why not."""
        if not self._server:
            return None if self.send(frame) else "send failed"
        addr = self.gate.address(sysid)
        if addr is None:
            return "no verified telemetry from it yet: its address is unknown"
        return None if self._sendto(frame, addr) else "send failed"

    def trust(self, sysid: int) -> str:
        """The trust mark of vehicle ``sysid``'s telemetry (:class:`~.trust.Trust`)."""
        return self.gate.label(sysid)

    def flush(self) -> None:
        self._next_flush = self._clock() + FLUSH_PERIOD
        if self.tlog is not None:
            self.tlog.flush()

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
        self.conn.close()


class ReplaySource:
    """A recorded ``.tlog`` played at ``speed`` x its recorded pace (see the module
    docstring). Raises OSError when the file cannot be read, ValueError when it holds no
    MAVLink frame."""

    replay = True

    def __init__(self, path: Path, speed: float = 1.0, *,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.path = Path(path)
        self.speed = speed
        self.stats = TlogStats()
        self.records = list(read_tlog(self.path, self.stats))
        if not self.records:
            raise ValueError(f"{self.path}: no MAVLink frame in this file")
        self._clock = clock
        self._wall0 = clock()
        self.t0 = self.records[0][0] * 1e-6
        self.t_end = self.records[-1][0] * 1e-6
        self._i = 0
        self._mav = mavlink.MAVLink(None)
        self.malformed = self.stats.malformed

    @property
    def description(self) -> str:
        return f"replay {self.path.name} x{self.speed:g}"

    @property
    def finished(self) -> bool:
        return self._i >= len(self.records)

    def now(self) -> float:
        """The log time being played [s, Unix], held at the end once finished."""
        return min(self.t0 + (self._clock() - self._wall0) * self.speed, self.t_end)

    def poll(self) -> list[tuple[float, Message]]:
        """The records due by now, decoded (a frame that does not decode is skipped)."""
        t_now = self.t0 + (self._clock() - self._wall0) * self.speed
        out: list[tuple[float, Message]] = []
        recs, i = self.records, self._i
        while i < len(recs) and recs[i][0] * 1e-6 <= t_now:
            t_us, frame = recs[i]
            i += 1
            try:
                m = self._mav.decode(bytearray(frame))
            except Exception:  # read_tlog checked it; defensive
                self.malformed += 1
                continue
            out.append((t_us * 1e-6, m))
        self._i = i
        return out

    def send(self, frame: bytes) -> bool:  # a log cannot be commanded
        return False

    def send_command(self, sysid: int, frame: bytes) -> str | None:
        return "a replay cannot be commanded"

    def trust(self, sysid: int) -> str:
        return "recorded"  # the gate's verdict when it was recorded: refused ones were not

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def messages(path: Path) -> list[tuple[float, Message]]:
    """Every decodable message of a ``.tlog`` with its record time [s, Unix], in order."""
    mav = mavlink.MAVLink(None)
    out = []
    for t_us, frame in read_tlog(Path(path)):
        try:
            out.append((t_us * 1e-6, mav.decode(bytearray(frame))))
        except Exception:
            continue
    return out
