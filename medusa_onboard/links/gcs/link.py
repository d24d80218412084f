"""The MAVLink 2 link of one vehicle to its ground stations over UDP.

Sent as system ``sysid``, component 1 (MAV_COMP_ID_AUTOPILOT1), to the destinations of
:class:`~.peers.Peers` (the configured ground stations; learnt ones only when allowed):

- ``HEARTBEAT`` every ``heartbeat_period`` of *wall* time (:meth:`GcsLink.heartbeat`, from
  a daemon task, so a ground station sees the vehicle even while the SITL world is paused):
  type MAV_TYPE_SUBMARINE (12) for a follower, MAV_TYPE_SURFACE_BOAT (11) for a leader
  (``role``, from the mission's plan, whatever the system id), autopilot
  MAV_AUTOPILOT_GENERIC, base_mode AUTO_ENABLED (+ HIL_ENABLED in SITL, + SAFETY_ARMED
  while armed and the thrusters are commanded, + CUSTOM_MODE_ENABLED
  once the role core has a mode), custom_mode the role core's mode (MEDUSA_FOLLOWER_MODE or
  MEDUSA_LEADER_MODE of the dialect), system_status STANDBY / ACTIVE / CRITICAL (vehicle
  link lost) / POWEROFF (last one, on stop);
- ``STATUSTEXT`` (:meth:`GcsLink.statustext`): every mode change, fault, command and
  parameter set (50 characters);
- the periodic messages of :mod:`.stream` (:meth:`GcsLink.publish`, from the control loop,
  on vehicle time).

Several frames due together go out as one datagram (ground stations parse a UDP link as a
byte stream).

With the vehicle's command key (:meth:`GcsLink.sign`), every frame sent is MAVLink 2
signed with it (link id :data:`TELEMETRY_LINK_ID`, the next timestamp saved with each
HEARTBEAT): a ground station holding the key can tell the vehicle's telemetry from a
forgery, and knows which address the vehicle speaks from (``medusa-monitor`` sends its
commands there only). A ground station without the key reads the frames as usual.

Received (:meth:`GcsLink.poll`, when the socket is readable): at most
:data:`MAX_DATAGRAMS_PER_POLL` datagrams per call (a flood cannot hold the control loop);
a datagram from an address that is not an admitted ground station
(:meth:`~.peers.Peers.admits`) is dropped unread and unanswered, counted
(``not_ground_station``) and logged at most once per :data:`REFUSAL_REPORT_PERIOD`. Each
admitted datagram is split into
frames by the resynchronising :class:`~medusa_onboard.links.vehicle.base.MavParser`;
garbage is counted, never raised. Messages addressed to another system are ignored.
What a ground station sends is answered at once:

- ``COMMAND_LONG`` / ``COMMAND_INT``: the actions of :mod:`.commands` go to the
  :class:`GcsHandler` (the daemon, which runs them on the role core) only when the frame is
  signed with the vehicle key (:class:`~medusa_onboard.links.signing.FrameVerifier`:
  signature first, then replay); otherwise COMMAND_ACK DENIED and a STATUSTEXT, counted by
  verdict. ``MAV_CMD_REQUEST_MESSAGE`` for AUTOPILOT_VERSION (148) and
  ``MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES`` send AUTOPILOT_VERSION and ACCEPTED; a
  request for a message this link streams is ACCEPTED (it comes with the stream); every
  other command UNSUPPORTED. ``SET_MODE`` is mapped like DO_SET_MODE (hold / resume).
- ``PARAM_REQUEST_LIST``: every parameter (PARAM_VALUE, REAL32, with count and index);
  ``PARAM_REQUEST_READ``: one, by index or id (an unknown one is ignored, as the protocol
  says); ``PARAM_SET``: signed, to the handler, which checks and applies it; the answer is a
  PARAM_VALUE with the value in force (the old one when refused) to every destination and
  the asker, and a STATUSTEXT with the reason; a refused one also a PARAM_ERROR to the
  asker (VALUE_OUT_OF_RANGE, READ_ONLY). An unsigned set gets the value in force back (to
  the asker), a PARAM_ERROR PERMISSION_DENIED and a refusal STATUSTEXT; a set of an unknown
  id is ignored.
- Refusals by the link (unsigned, bad signature, replay, no key) are logged and told in a
  STATUSTEXT at most once per :data:`REFUSAL_REPORT_PERIOD` (counted in between): a
  flood of forged frames floods neither the log nor the ground station.
- ``FILE_TRANSFER_PROTOCOL``: a NAK (error FileNotFound) at once, so MAVProxy's ``param
  fetch`` falls back to PARAM_REQUEST_LIST without waiting for its FTP timeout.
- ``MISSION_REQUEST_LIST`` / ``MISSION_REQUEST_INT`` / ``MISSION_REQUEST``: the path as a
  read-only mission (:mod:`.mission`); an upload (``MISSION_COUNT``) is DENIED.
- ``HEARTBEAT``: the ground station is alive.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Protocol

from medusa_onboard.common.geo import GeoOrigin, LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.gcs.commands import ACTIONS, SET_MODE, mav_result, to_command
from medusa_onboard.links.gcs.mission import PathMission
from medusa_onboard.links.gcs.peers import Peers, Throttle
from medusa_onboard.links.gcs.stream import (
    StreamRates,
    StreamScheduler,
    VehicleStatus,
    stream_messages,
)
from medusa_onboard.links.signing import (
    FrameVerifier,
    Verdict,
    save_tx_timestamp,
    setup_signing,
)
from medusa_onboard.links.vehicle.base import MavParser, mav_type, pack
from medusa_onboard.roles.commands import Command, CommandResult
from medusa_onboard.roles.params import ParamResult

log = logging.getLogger(__name__)

GCS_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1: a ground station creates a vehicle for it
PARAM_ID_LEN = 16
FTP_NAK = 129  # MAVFTP opcode
FTP_FILE_NOT_FOUND = 10  # MAVFTP error code
REFUSAL_REPORT_PERIOD = 1.0  # s of wall time: refused frames logged and told at most this often
MAX_DATAGRAMS_PER_POLL = 256  # datagrams read per poll at most; the rest wait in the socket
TELEMETRY_LINK_ID = 1  # signing link id of the vehicle's own frames (its stream: 1, sysid, 1)

STANDBY = mavlink.MAV_STATE_STANDBY
ACTIVE = mavlink.MAV_STATE_ACTIVE
CRITICAL = mavlink.MAV_STATE_CRITICAL
POWEROFF = mavlink.MAV_STATE_POWEROFF

Tap = Callable[[bytes], None]
Address = tuple[str, int]

_STREAMED = {  # message ids a REQUEST_MESSAGE may ask for that come with the stream
    mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    mavlink.MAVLINK_MSG_ID_VFR_HUD, mavlink.MAVLINK_MSG_ID_ATTITUDE,
    mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
}


class GcsHandler(Protocol):
    """What the link asks the vehicle (the daemon implements it on the role core)."""

    def command(self, cmd: Command, value: float) -> CommandResult: ...

    def param_ids(self) -> list[str]: ...

    def param_value(self, pid: str) -> float: ...

    def param_set(self, pid: str, value: float) -> ParamResult | None:
        """None for an unknown id."""
        ...


@dataclass(slots=True)
class GcsStats:
    """Counters of a :class:`GcsLink`, one increment per event."""

    heartbeats_out: int = 0
    statustexts_out: int = 0
    streams_out: int = 0  # stream bursts sent
    frames_out: int = 0
    send_errors: int = 0
    datagrams_in: int = 0
    frames_in: int = 0
    malformed: int = 0  # datagrams with bytes that are no valid frame
    gcs_heartbeats: int = 0
    commands_accepted: int = 0
    commands_refused: int = 0  # signed, refused by the core (DENIED / TEMPORARILY_REJECTED)
    commands_unsupported: int = 0
    requests_answered: int = 0  # REQUEST_MESSAGE / capabilities
    unsigned: int = 0  # actions and parameter sets refused: not signed
    bad_signature: int = 0  # ... wrong key or altered frame
    replay: int = 0  # ... a timestamp not newer than the stream's last one
    future: int = 0  # ... a timestamp more than 60 s ahead of the vehicle's clock
    no_key: int = 0  # ... the vehicle has no command key
    param_requests: int = 0  # PARAM_REQUEST_LIST / _READ answered
    param_sets_accepted: int = 0
    param_sets_refused: int = 0
    ftp_naks: int = 0
    mission_requests: int = 0
    ignored: int = 0  # valid frames we do not act on (or not addressed to us)
    not_ground_station: int = 0  # datagrams from an address not admitted: dropped unread
    peers_learnt: int = 0
    peers_dropped: int = 0


class GcsLink:
    """MAVLink link of vehicle ``sysid`` of ``role`` (``"follower"`` / ``"leader"``: its
    HEARTBEAT type and its commands' modes) to ground stations (see the module docstring).

    ``local`` is the (host, port) we bind (port 0: ephemeral), ``targets`` the configured
    ground stations. ``handler`` runs commands and parameters (None: every one refused),
    ``verifier`` checks signatures (None: no command key, every action DENIED). ``mission``
    is the path served as a mission. ``tap`` receives every frame sent or received (the
    .tlog). ``hil`` adds MAV_MODE_FLAG_HIL_ENABLED.
    """

    def __init__(
        self,
        sysid: int,
        local: tuple[str, int],
        targets: Sequence[tuple[str, int]],
        *,
        role: str,
        rates: StreamRates | None = None,
        origin: GeoOrigin | None = None,
        handler: GcsHandler | None = None,
        verifier: FrameVerifier | None = None,
        mission: PathMission | None = None,
        allow_others: bool = False,
        max_peers: int = 4,
        peer_timeout: float = 10.0,
        hil: bool = False,
        tap: Tap | None = None,
        wall_clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        self.sysid = sysid
        self.role = role
        self.follower = mav_type(role) == mavlink.MAV_TYPE_SUBMARINE
        self.local = (local[0], int(local[1]))
        self.peers = Peers(targets, allow_others=allow_others, max_peers=max_peers,
                           peer_timeout=peer_timeout)
        self.frame = LocalFrame(origin)
        self.scheduler = StreamScheduler(rates or StreamRates())
        self.handler = handler
        self.verifier = verifier
        self.mission = mission
        self.hil = hil
        self.tap = tap
        self.stats = GcsStats()
        self.state = STANDBY
        self.armed = False
        self.custom_mode = 0  # the role core's mode, MEDUSA_FOLLOWER_MODE / _LEADER_MODE
        self.last_gcs_heartbeat: float | None = None  # wall clock of the last one
        self._wall = wall_clock
        self._mav = mavlink.MAVLink(None, sysid, GCS_COMPID)
        self._parser = MavParser()
        self._udp = DatagramEndpoint(self.local, name="gcs", broadcast=True)
        self._refusals = Throttle(REFUSAL_REPORT_PERIOD)  # refused commands and sets
        self._strangers = Throttle(REFUSAL_REPORT_PERIOD)  # datagrams not admitted
        self._tx_state: Path | None = None  # where the signing timestamp is saved

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Resolve the configured ground stations and bind the socket (non-blocking,
        broadcast allowed). Raises OSError, ValueError (a host that cannot be resolved)."""
        self.peers.resolve()
        self._udp.open()

    def sign(self, key: bytes, tx_state: Path | None) -> None:
        """Sign every frame sent from now on with ``key`` (the vehicle's command key) on
        :data:`TELEMETRY_LINK_ID`; the next timestamp saved in ``tx_state`` (each
        HEARTBEAT) so a restart never goes back. Raises ValueError (a bad key)."""
        setup_signing(self._mav, key, TELEMETRY_LINK_ID, tx_state)
        self._tx_state = tx_state

    @property
    def signed(self) -> bool:
        """True when the frames sent are signed (:meth:`sign`)."""
        return bool(self._mav.signing.sign_outgoing)

    def close(self) -> None:
        self._udp.close()

    def fileno(self) -> int:
        return self._udp.fileno()

    @property
    def local_address(self) -> tuple[str, int] | None:
        return self._udp.local_address

    @property
    def targets(self) -> list[Address]:
        """Where the telemetry goes now."""
        return self.peers.destinations()

    def gcs_alive(self, timeout: float = 5.0) -> bool:
        """A GCS HEARTBEAT arrived within ``timeout`` wall seconds."""
        t = self.last_gcs_heartbeat
        return t is not None and self._wall() - t <= timeout

    # ------------------------------------------------------------------ sending
    def _frame(self, msg: mavlink.MAVLink_message) -> bytes:
        frame = pack(self._mav, msg)
        if self.tap is not None:
            self.tap(frame)
        return frame

    def _send(self, msgs: list[mavlink.MAVLink_message], to: Address | None = None,
              also: Address | None = None) -> None:
        """One datagram holding ``msgs`` to ``to`` (default: every destination, and
        ``also`` if it is not one of them)."""
        if not self._udp.is_open or not msgs:
            return
        frames = [self._frame(m) for m in msgs]
        data = b"".join(frames)
        if to is not None:
            dests = [to]
        else:
            dests = self.peers.destinations()
            if also is not None and also not in dests:
                dests.append(also)
        for addr in dests:
            if self._udp.send_to(data, addr):
                self.stats.frames_out += len(frames)
            else:  # nobody listening (ICMP), no route, buffer full
                self.stats.send_errors += 1

    def heartbeat(self, state: int | None = None) -> None:
        """Send one HEARTBEAT (``state`` updates :attr:`state` first); drops the learnt
        ground stations that fell silent."""
        for addr in self.peers.expire(self._wall()):
            self.stats.peers_dropped += 1
            log.info("gcs: ground station at %s:%d silent, dropped", *addr,
                     extra={"event": "link", "link": "gcs", "state": "down",
                            "peer": list(addr)})
        if state is not None:
            self.state = state
        mode = mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.custom_mode:
            mode |= mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.hil:
            mode |= mavlink.MAV_MODE_FLAG_HIL_ENABLED
        if self.armed:
            mode |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        self._send([self._mav.heartbeat_encode(
            mav_type(self.role), mavlink.MAV_AUTOPILOT_GENERIC, mode, self.custom_mode,
            self.state)])
        self.stats.heartbeats_out += 1
        if self._tx_state is not None:
            save_tx_timestamp(self._mav, self._tx_state)

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_NOTICE,
                   also: Address | None = None) -> None:
        """Send one STATUSTEXT (``text`` cut to the field's 50 bytes) to every destination
        (and ``also``)."""
        self._send([self._mav.statustext_encode(severity, text.encode()[:50])], also=also)
        self.stats.statustexts_out += 1

    def due(self, t: float) -> bool:
        """True when some periodic message is due at vehicle time ``t`` [s]."""
        return self.scheduler.any_due(t)

    def publish(self, status: VehicleStatus) -> bool:
        """Send the periodic messages due at ``status.t``; returns whether any was."""
        groups = self.scheduler.due(status.t)
        if not groups:
            return False
        self._send(stream_messages(self._mav, status, groups, self.frame))
        self.stats.streams_out += 1
        return True

    # ------------------------------------------------------------------ receiving
    def poll(self) -> int:
        """Read and handle the datagrams waiting (non-blocking, at most
        :data:`MAX_DATAGRAMS_PER_POLL`); returns how many. Never raises."""
        n = 0
        for data, addr in self._udp.datagrams():
            n += 1
            if not self.peers.admits(addr):
                self._stranger(addr)
            else:
                self._handle(data, addr)
            if n >= MAX_DATAGRAMS_PER_POLL:
                break
        return n

    def _stranger(self, addr: Address) -> None:
        """A datagram from an address that is not an admitted ground station: dropped
        unread, never answered; counted, logged at most once a period."""
        self.stats.not_ground_station += 1
        held = self._strangers.due(self._wall())
        if held is not None:
            log.warning("gcs: datagram from %s:%d refused: not a configured ground station "
                        "(allow_others off or full)%s", *addr,
                        f" (and {held} more refused)" if held else "",
                        extra={"event": "security", "what": "not a ground station",
                               "peer": list(addr), "refused": self.stats.not_ground_station})

    def _handle(self, data: bytes, addr: Address) -> None:
        try:
            self._on_datagram(data, addr)
        except Exception:  # defensive: a GCS must never take the vehicle down
            self.stats.malformed += 1
            log.exception("gcs: datagram from %s handling failed", addr)

    def _on_datagram(self, data: bytes, addr: Address) -> None:
        st = self.stats
        st.datagrams_in += 1
        msgs, malformed = self._parser.parse_datagram(data)
        if malformed:
            st.malformed += 1
        for m in msgs:
            st.frames_in += 1
            if self.tap is not None:
                self.tap(bytes(m.get_msgbuf()))
            if m.get_srcSystem() == self.sysid:  # our own frame looped back
                st.ignored += 1
                continue
            if self.peers.heard((addr[0], int(addr[1])), self._wall()) == "learnt":
                st.peers_learnt += 1
                log.info("gcs: ground station at %s:%d", *addr,
                         extra={"event": "link", "link": "gcs", "state": "up",
                                "peer": list(addr)})
            self._on_message(m, (addr[0], int(addr[1])))

    def _for_us(self, m: mavlink.MAVLink_message) -> bool:
        ts = getattr(m, "target_system", 0)
        tc = getattr(m, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, GCS_COMPID)

    def _on_message(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        st = self.stats
        mid = m.get_msgId()
        if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            st.gcs_heartbeats += 1
            self.last_gcs_heartbeat = self._wall()
            return
        handler = _HANDLERS.get(mid)
        if handler is None or not self._for_us(m):
            st.ignored += 1
            return
        handler(self, m, addr)

    # -- security -------------------------------------------------------------------------
    def _signed(self, m: mavlink.MAVLink_message) -> str | None:
        """None when the frame is signed with the vehicle key and new; else why not
        (counted)."""
        st = self.stats
        if self.verifier is None:
            st.no_key += 1
            return "no command key on this vehicle"
        verdict = self.verifier.check(bytes(m.get_msgbuf()))
        if verdict is Verdict.OK:
            return None
        if verdict is Verdict.UNSIGNED:
            st.unsigned += 1
            return "not signed"
        if verdict is Verdict.REPLAY:
            st.replay += 1
            return "replayed"
        if verdict is Verdict.FUTURE:
            st.future += 1
            return "stamp >60 s ahead of vehicle clock"
        st.bad_signature += 1
        return "bad signature" if verdict is Verdict.BAD_SIGNATURE else "malformed signature"

    # -- commands -------------------------------------------------------------------------
    def _ack(self, m: mavlink.MAVLink_message, command: int, result: int, addr: Address) -> None:
        self._send([self._mav.command_ack_encode(command, result, 0, 0, m.get_srcSystem(),
                                                 m.get_srcComponent())], to=addr)

    def _on_command(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        st = self.stats
        command = int(m.command)
        if command in (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                       mavlink.MAV_CMD_REQUEST_MESSAGE):
            want = round(m.param1) if math.isfinite(m.param1) else -1
            if (command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                    or want == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION):
                self._ack(m, command, mavlink.MAV_RESULT_ACCEPTED, addr)
                self._send([self._autopilot_version()], to=addr)
            elif want in _STREAMED:
                self._ack(m, command, mavlink.MAV_RESULT_ACCEPTED, addr)
            else:
                self._ack(m, command, mavlink.MAV_RESULT_UNSUPPORTED, addr)
            st.requests_answered += 1
            return
        if command not in ACTIONS:
            st.commands_unsupported += 1
            self._ack(m, command, mavlink.MAV_RESULT_UNSUPPORTED, addr)
            return
        p1 = m.param2 if command == mavlink.MAV_CMD_DO_SET_MODE else m.param1
        self._action(m, command, float(p1), addr)

    def _on_set_mode(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        if m.target_system != self.sysid:
            self.stats.ignored += 1
            return
        self._action(m, SET_MODE, float(m.custom_mode), addr)

    def _action(self, m: mavlink.MAVLink_message, command: int, p1: float,
                addr: Address) -> None:
        """A command that acts: signature, then the core; one COMMAND_ACK, a STATUSTEXT."""
        st = self.stats
        why = self._signed(m)
        if why is not None:
            self._ack(m, command, mavlink.MAV_RESULT_DENIED, addr)
            self._refused(f"command {command} refused: {why}", addr)
            return
        mapped = to_command(command, p1, self.follower)
        if isinstance(mapped, str) or self.handler is None:
            st.commands_refused += 1
            self._ack(m, command, mavlink.MAV_RESULT_DENIED, addr)
            self._refused(mapped if isinstance(mapped, str) else "no handler", addr)
            return
        cmd, value = mapped
        res = self.handler.command(cmd, value)
        if res.accepted:
            st.commands_accepted += 1
        else:
            st.commands_refused += 1
        self._ack(m, command, mav_result(res), addr)
        sev = mavlink.MAV_SEVERITY_NOTICE if res.accepted else mavlink.MAV_SEVERITY_WARNING
        self.statustext(f"{cmd.value}: {res.reason}", sev, also=addr)

    def _refused(self, text: str, addr: Address) -> None:
        """Log and tell a refusal (the COMMAND_ACK went already), at most once per
        :data:`REFUSAL_REPORT_PERIOD`: a flood of forged frames must not flood the log
        and the ground station; the next report counts the ones in between."""
        held = self._refusals.due(self._wall())
        if held is None:
            return
        if held:
            text += f" (and {held} more refused)"
        log.warning("gcs: %s (from %s:%d)", text, *addr,
                    extra={"event": "command", "accepted": False, "reason": text,
                           "peer": list(addr)})
        self.statustext(text, mavlink.MAV_SEVERITY_WARNING, also=addr)

    def _autopilot_version(self) -> mavlink.MAVLink_message:
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        return self._mav.autopilot_version_encode(caps, 0, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                  0, 0, self.sysid)

    # -- parameters -----------------------------------------------------------------------
    def _param_msg(self, pid: str, value: float, index: int,
                   count: int) -> mavlink.MAVLink_message:
        return self._mav.param_value_encode(pid.encode(), float(value),
                                            mavlink.MAV_PARAM_TYPE_REAL32, count, index)

    def _param_error(self, m: mavlink.MAVLink_message, pid: str, index: int,
                     error: int) -> mavlink.MAVLink_message:
        return self._mav.param_error_encode(m.get_srcSystem(), m.get_srcComponent(),
                                            pid.encode(), index, error)

    def _on_param_list(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        h = self.handler
        if h is None:
            self.stats.ignored += 1
            return
        self.stats.param_requests += 1
        ids = h.param_ids()
        self._send([self._param_msg(p, h.param_value(p), i, len(ids))
                    for i, p in enumerate(ids)], to=addr)

    def _on_param_read(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        h = self.handler
        if h is None:
            self.stats.ignored += 1
            return
        ids = h.param_ids()
        index = int(m.param_index)
        pid = ids[index] if 0 <= index < len(ids) else _text(m.param_id)
        if pid not in ids:
            self.stats.ignored += 1
            return
        self.stats.param_requests += 1
        self._send([self._param_msg(pid, h.param_value(pid), ids.index(pid), len(ids))],
                   to=addr)

    def _on_param_set(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        st = self.stats
        h = self.handler
        pid = _text(m.param_id)
        ids = h.param_ids() if h is not None else []
        if h is None or pid not in ids:
            st.ignored += 1
            return
        why = self._signed(m)
        if why is None and m.param_type not in (mavlink.MAV_PARAM_TYPE_REAL32, 0):
            why = f"type {m.param_type}: {pid} is a REAL32"
        if why is not None:  # the value in force back, the refusal reported (rate-limited)
            st.param_sets_refused += 1
            self._send([self._param_msg(pid, h.param_value(pid), ids.index(pid), len(ids)),
                        self._param_error(m, pid, ids.index(pid),
                                          mavlink.MAV_PARAM_ERROR_PERMISSION_DENIED)], to=addr)
            self._refused(f"PARAM_SET {pid} refused: {why}", addr)
            return
        res = h.param_set(pid, float(m.param_value))
        assert res is not None
        if res.accepted:
            st.param_sets_accepted += 1
        else:
            st.param_sets_refused += 1
            self._send([self._param_error(
                m, pid, ids.index(pid), mavlink.MAV_PARAM_ERROR_READ_ONLY if res.read_only
                else mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)], to=addr)
        log.log(logging.INFO if res.accepted else logging.WARNING, "param %s", res.reason,
                extra={"event": "param", "id": pid, "requested": float(m.param_value),
                       "value": res.value, "accepted": res.accepted, "reason": res.reason,
                       "peer": list(addr)})
        self._send([self._param_msg(pid, res.value, ids.index(pid), len(ids))], also=addr)
        sev = mavlink.MAV_SEVERITY_NOTICE if res.accepted else mavlink.MAV_SEVERITY_WARNING
        self.statustext(res.reason, sev, also=addr)

    # -- file transfer and mission ----------------------------------------------------------
    def _on_ftp(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        """NAK every MAVFTP request at once (FileNotFound): no file system here; to a
        broadcast one too (MAVProxy's first request, before it picked a vehicle)."""
        req = bytes(m.payload)
        seq = (req[0] | req[1] << 8) if len(req) >= 2 else 0
        session = req[2] if len(req) > 2 else 0
        opcode = req[3] if len(req) > 3 else 0
        nak = bytearray(251)
        nak[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        nak[2] = session
        nak[3] = FTP_NAK
        nak[4] = 1  # size: one error byte
        nak[5] = opcode  # req_opcode
        nak[12] = FTP_FILE_NOT_FOUND
        self.stats.ftp_naks += 1
        self._send([self._mav.file_transfer_protocol_encode(
            0, m.get_srcSystem(), m.get_srcComponent(), list(nak))], to=addr)

    def _on_mission_list(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        self.stats.mission_requests += 1
        mtype = getattr(m, "mission_type", 0)
        n = len(self.mission) if self.mission is not None and mtype == 0 else 0
        self._send([self._mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(), n,
                                                   mtype)], to=addr)

    def _on_mission_request(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        self.stats.mission_requests += 1
        mission = self.mission
        seq = int(m.seq)
        if mission is None or getattr(m, "mission_type", 0) != 0 or not 0 <= seq < len(mission):
            self._send([self._mav.mission_ack_encode(
                m.get_srcSystem(), m.get_srcComponent(), mavlink.MAV_MISSION_INVALID_SEQUENCE,
                getattr(m, "mission_type", 0))], to=addr)
            return
        lat, lon = mission.latlon_e7[seq]
        self._send([self._mav.mission_item_int_encode(
            m.get_srcSystem(), m.get_srcComponent(), seq, mavlink.MAV_FRAME_GLOBAL_INT,
            mavlink.MAV_CMD_NAV_WAYPOINT, int(seq == 0), 1, 0.0, 0.0, 0.0, math.nan, lat, lon,
            0.0)], to=addr)

    def _on_mission_upload(self, m: mavlink.MAVLink_message, addr: Address) -> None:
        self.stats.mission_requests += 1
        self._send([self._mav.mission_ack_encode(
            m.get_srcSystem(), m.get_srcComponent(), mavlink.MAV_MISSION_DENIED,
            getattr(m, "mission_type", 0))], to=addr)
        self.statustext("mission upload refused: the plan is the mission file",
                        mavlink.MAV_SEVERITY_WARNING, also=addr)

    def report(self) -> dict:
        rep: dict = asdict(self.stats)
        rep["local"] = list(self.local_address or self.local)
        rep["targets"] = [list(t) for t in self.targets]
        if self.verifier is not None:
            rep["signing"] = asdict(self.verifier.stats)
        return rep


_HANDLERS: dict[int, Callable[[GcsLink, mavlink.MAVLink_message, Address], None]] = {
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG: GcsLink._on_command,
    mavlink.MAVLINK_MSG_ID_COMMAND_INT: GcsLink._on_command,
    mavlink.MAVLINK_MSG_ID_SET_MODE: GcsLink._on_set_mode,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: GcsLink._on_param_list,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: GcsLink._on_param_read,
    mavlink.MAVLINK_MSG_ID_PARAM_SET: GcsLink._on_param_set,
    mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: GcsLink._on_ftp,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: GcsLink._on_mission_list,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT: GcsLink._on_mission_request,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST: GcsLink._on_mission_request,
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT: GcsLink._on_mission_upload,
}


def _text(v: bytes | str) -> str:
    s = v.decode("ascii", errors="replace") if isinstance(v, bytes | bytearray) else str(v)
    return s.rstrip("\x00")
