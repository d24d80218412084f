"""The emulated modems' own frames on the SITL's acoustic channel.

A frame an emulator puts on the channel is a header (:data:`HEADER`, little-endian) and
the payload the host gave (an instant message's bytes; an acknowledgement carries how long
the acknowledging modem held the IM, :mod:`sitl.emulator.modem`)::

    magic 0xE5 | kind (IM 1, IMS 2, ACK 3) | src address | dst address | flags (bit 0:
    ack requested, bits 1-2: source level) | t_tx [s, world: the transmission start] |
    CRC-16 of the payload

The header is the modem's own framing (preamble, addresses, FEC): the channel counts only
the payload in the airtime (the mission's bit rate, as for a simulated modem) and flips
bits only in the payload (``AcousticChannel.transmit(..., header=HEADER.size)``), so a
frame through the emulator takes the channel's random draws a simulated modem's frame of
the same payload takes. ``t_tx`` is ground truth the receiving emulator uses only to size
its RSSI (from the distance the flight time gives), never to stamp anything; the CRC
tells it the payload's integrity.
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

HEADER = struct.Struct("<BBBBBdH")
MAGIC = 0xE5
IM, IMS, ACK = 1, 2, 3
KINDS = {IM: "im", IMS: "ims", ACK: "ack"}
FLAG_ACK = 1
BROADCAST = 255


@dataclass(frozen=True, slots=True)
class AirFrame:
    """One emulated modem frame (see the module docstring)."""

    kind: int
    src: int
    dst: int
    ack: bool
    t_tx: float
    payload: bytes
    intact: bool = True  # False: the CRC failed (the channel flipped payload bits)
    level: int = 0  # the sender's source level (0 loudest .. 3), for the RSSI

    def encode(self) -> bytes:
        crc = binascii.crc_hqx(self.payload, 0xFFFF)
        flags = (FLAG_ACK if self.ack else 0) | (self.level & 3) << 1
        return HEADER.pack(MAGIC, self.kind, self.src, self.dst, flags, self.t_tx,
                           crc) + self.payload


def decode(frame: bytes) -> AirFrame | None:
    """The frame, or None when it is not an emulated modem's frame (too short, wrong
    magic or kind, no payload)."""
    if len(frame) <= HEADER.size:
        return None
    magic, kind, src, dst, flags, t_tx, crc = HEADER.unpack_from(frame)
    if magic != MAGIC or kind not in KINDS:
        return None
    payload = frame[HEADER.size:]
    return AirFrame(kind, src, dst, bool(flags & FLAG_ACK), t_tx, payload,
                    binascii.crc_hqx(payload, 0xFFFF) == crc, flags >> 1 & 3)
