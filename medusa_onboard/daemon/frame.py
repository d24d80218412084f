"""One control frame of the daemon, in exactly the order of ``sitl/simulate.py``.

For a sensor sample ``nav`` at vehicle time ``t`` [s] (SITL: one per lockstep frame, the
clock already advanced to ``t``), :meth:`FrameRunner.frame` does:

a. ``modem.drain()`` (lockstep SITL); every packet of ``modem.ready()`` goes to
   ``core.on_packet(t, p.t_rx_start, p.data, p.t_rx_modem)``;
b. leaders: every radio message waiting goes to ``core.on_radio``;
c. ``core.on_sensors(nav)``; ``out = core.tick(t)``;
d. the transmissions from (a) and (c) are handed to the modem. In SITL one is handed over
   in the frame where it becomes due (it starts before ``t + frame_period``), so that it is
   built in that frame *after* (c), with the freshest state, as the in-process simulator
   builds it (the simulated modem would otherwise build it in the next frame's (a), before
   that frame's sensors); then ``modem.drain()``. Hardware drivers get it at once (they
   time it themselves);
e. leaders: ``out.radio`` on the surface radio;
f. ``vehicle.command(t, out.cmd_port, out.cmd_stbd, out.cmd_vert)`` [thrust, %]: in SITL this answer
   releases the world, so (d) and (e) are already on the wire (loopback UDP is in the
   receiver's queue when ``sendto`` returns).

Every acoustic frame received or transmitted is written to the ``.tlog`` (a packet split
into its MAVLink frames); :class:`DaemonStats` counts what happened.
"""

from __future__ import annotations

import asyncio
import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from medusa_onboard.daemon.link_set import Links
from medusa_onboard.daemon.role_core import Core
from medusa_onboard.links.vehicle.base import MavParser
from medusa_onboard.roles.core_io import NavSample, TickOutput, Transmission

_SLACK = 1e-9  # s: a transmission due at t + frame_period is the next frame's


@dataclass
class DaemonStats:
    """Counters of the control loop."""

    samples: int = 0  # sensor samples received
    frames: int = 0  # control frames run (ticks)
    skipped: int = 0  # hardware: samples between ticks
    packets: int = 0  # acoustic packets handed to the core
    transmissions: int = 0  # acoustic transmissions handed to the modem
    late_transmissions: int = 0  # handed over after their start time (started late)
    radio_in: int = 0
    radio_out: int = 0
    frame_errors: int = 0  # frames that raised (answered with zero thrust)
    log_errors: int = 0  # failures writing logs / telemetry (control unaffected)


class FrameRunner:
    """Runs control frames for ``core`` on ``links`` (see the module docstring);
    ``tlog`` receives every acoustic MAVLink frame."""

    def __init__(self, core: Core, links: Links, tlog: Callable[[bytes], None]) -> None:
        self.core = core
        self.links = links
        self.stats = DaemonStats()
        self.armed = False  # the last frame commanded the thrusters (no zero() since)
        s = links.s
        # lockstep: the modem's socket is read at fixed points of the frame (ModemDriver.drain)
        self._drain: Callable[[], int] | None = links.modem.drain if s.lockstep else None
        # SITL: hand a transmission over this long before it starts [s]
        # (ModemConfigBase.handover: in the frame before, as sitl.simulate builds it; a
        # modem-clock EvoLogics its IMS lead earlier still); hardware: at once
        self._lead = s.modem.handover if s.lockstep else math.inf
        # lockstep with a modem-clock driver: its tasks that this frame's clock woke (the
        # EvoLogics clock read) write before the frame answers the world, so the emulated
        # modem reads them at this frame's COLLECT (sitl.emulator.lockstep), not by chance
        self._yield = s.lockstep and links.modem.modem_clock
        self._tlog = tlog
        self._parser = MavParser()  # splits acoustic packets into frames for the tlog
        self._tx: list[tuple[float, int, Transmission]] = []  # (t_send, order, tx) heap
        self._tx_n = 0

    def tap_packet(self, data: bytes) -> None:
        """Write an acoustic packet's MAVLink frames to the tlog."""
        for m in self._parser.parse_packet(data):
            self._tlog(m.get_msgbuf())

    def _tapped(self, build: Callable[..., bytes]) -> Callable[..., bytes]:
        def tapped(t_tx: float, *modem: float | None) -> bytes:
            data = build(t_tx, *modem)
            self.tap_packet(data)
            return data

        return tapped

    async def frame(self, nav: NavSample) -> TickOutput:
        """One control frame at ``t = nav.t``, steps (a) to (f) of the module docstring."""
        t = nav.t
        core = self.core
        st = self.stats
        if self._drain is not None:
            self._drain()
        txs: list[Transmission] = []
        for p in self.links.modem.ready():
            st.packets += 1
            self.tap_packet(p.data)
            txs += core.on_packet(t, p.t_rx_start, p.data, p.t_rx_modem)
        radio = self.links.radio
        if radio is not None:
            msgs = radio.ready()
            if msgs:
                self.links.radio_rx_wall = time.monotonic()
                st.radio_in += len(msgs)
                for msg in msgs:
                    core.on_radio(msg)  # type: ignore[union-attr]  # leaders only
        core.on_sensors(nav)
        out = core.tick(t)
        txs += out.acoustic
        await self._transmit(t, txs)
        if radio is not None:
            for msg in out.radio:
                radio.send(msg)
                st.radio_out += 1
        await self.links.vehicle.command(t, out.cmd_port, out.cmd_stbd, out.cmd_vert)
        self.armed = True
        st.frames += 1
        return out

    async def _transmit(self, t: float, txs: list[Transmission]) -> None:
        """Step (d): hand over what is due now, earliest first (see the module docstring)."""
        heap = self._tx
        for tx in txs:
            self._tx_n += 1
            heapq.heappush(heap, (tx.t_send, self._tx_n, tx))
        horizon = t + self._lead - _SLACK
        st = self.stats
        while heap and heap[0][0] < horizon:
            t_send, _, tx = heapq.heappop(heap)
            if t_send < t - _SLACK:
                st.late_transmissions += 1
            st.transmissions += 1
            await self.links.modem.send(t_send, self._tapped(tx.build),
                                        t_send_modem=tx.t_send_modem)
        if self._yield:
            await asyncio.sleep(0)
        if self._drain is not None:
            self._drain()
