"""Which telemetry the monitor believes, and where each vehicle is: the telemetry gate.

A vehicle signs every frame it sends with its own key (``GcsLink.sign``, link id 1). With
that key (``--keys DIR``: ``DIR/vehicle-N.key``) the gate checks every frame claiming
system N (:class:`~medusa_onboard.links.signing.FrameVerifier`, in memory: signature, then
replay): a frame that fails is dropped and counted (``refused``), so a forged STATUSTEXT
"abort" or a fake abort HEARTBEAT from another socket never reaches the dashboard. The
clock windows are :data:`CLOCK_WINDOW` (a day) here, not the vehicles' 60 s: a vehicle
whose clock is wrong must still be seen (with 60 s it would vanish from the dashboard);
what that lets through is a replay of the vehicle's own frames of the last day, and only
before its first live frame (each stream's stamps must then grow). The address of the
latest verified frame is the vehicle's address: the only one its commands go to
(:meth:`TelemetryGate.address`).

Without the vehicle's key nothing can be verified: the frames are shown, marked
``unsigned``, and the first address heard is the vehicle's; frames for it from another
address are shown marked ``other addr`` (counted). Frames of ground stations (sysid 255,
MAV_TYPE_GCS) and of systems that sent nothing yet pass as they are (the fleet model sorts
them out).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from medusa_onboard.links.signing import FrameVerifier, Verdict, read_key_file, vehicle_key_path

Address = tuple[str, int]
CLOCK_WINDOW = 86400.0
"""How far a vehicle's signing clock may be from ours, either way, for its first frame [s]."""
GROUND_STATIONS = frozenset({0, 255})
"""System ids never taken for a vehicle (broadcast, ground stations)."""


@dataclass
class Trust:
    """What the gate knows of one vehicle's frames (shown in its dashboard row)."""

    keyed: bool  # its key is known: every frame shown was verified
    address: Address | None = None  # where its verified (or, without key, first) frames came from
    verified: int = 0  # frames shown, signature good
    unsigned: int = 0  # frames shown without verification (no key)
    refused: int = 0  # frames dropped: bad signature, replay, unsigned while keyed, ...
    other_address: int = 0  # frames shown (no key) that came from another address

    @property
    def label(self) -> str:
        """The dashboard's trust cell."""
        if self.keyed:
            return f"signed{' !' + str(self.refused) if self.refused else ''}"
        return "unsigned" + (" +addr" if self.other_address else "")


class TelemetryGate:
    """The policy of the module docstring. ``key_dir``: the vehicles' keys (None: none)."""

    def __init__(self, key_dir: Path | None, clock: Callable[[], float] = time.time) -> None:
        self.key_dir = None if key_dir is None else Path(key_dir)
        self._clock = clock
        self.vehicles: dict[int, Trust] = {}
        self._verifiers: dict[int, FrameVerifier] = {}

    def _trust(self, sysid: int) -> Trust:
        t = self.vehicles.get(sysid)
        if t is None:
            key = None
            if self.key_dir is not None:
                try:
                    key = read_key_file(vehicle_key_path(self.key_dir, sysid))
                except ValueError:
                    key = None  # the signer tells why when a command is tried
            if key is not None:
                self._verifiers[sysid] = FrameVerifier(
                    key, new_stream_window=CLOCK_WINDOW, future_window=CLOCK_WINDOW,
                    clock=self._clock)
            t = self.vehicles[sysid] = Trust(keyed=key is not None)
        return t

    def admit(self, frame: bytes, sysid: int, addr: Address | None) -> bool:
        """Whether one frame of system ``sysid`` from ``addr`` (None: a point-to-point
        connection) may reach the dashboard; counted on the vehicle's :class:`Trust`."""
        if sysid in GROUND_STATIONS:
            return True
        t = self._trust(sysid)
        verifier = self._verifiers.get(sysid)
        if verifier is not None:
            if verifier.check(frame) is not Verdict.OK:
                t.refused += 1
                return False
            t.verified += 1
            t.address = addr
            return True
        t.unsigned += 1
        if t.address is None:
            t.address = addr
        elif addr != t.address:
            t.other_address += 1
        return True

    def address(self, sysid: int) -> Address | None:
        """Where vehicle ``sysid``'s commands go: the address of its latest verified frame
        (None: none verified yet, or no key)."""
        t = self.vehicles.get(sysid)
        return t.address if t is not None and t.keyed and t.verified else None

    def label(self, sysid: int) -> str:
        t = self.vehicles.get(sysid)
        return "-" if t is None else t.label
