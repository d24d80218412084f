"""The lockstep exchange between the world's acoustic link and an emulated modem (UDP).

It extends the simulated modem's wire format (``medusa_onboard.links.modem.simulated``):

* emulator -> world, hello: :data:`EMU_HELLO` ``'<BB16sB'`` (0, sysid, run token or 16
  zero bytes, :data:`EMU_MARK`): the world binds the sysid to this address and marks the
  node an emulator (it then gets ticks and collects); answered with the usual welcome;
* emulator -> world, transmission: as a simulated modem's (``'<Bd'`` sysid, t_send +
  frame), but ``t_send`` in world time and the frame one of :mod:`sitl.emulator.air`;
* emulator -> world, ack: :data:`ACK` ``'<BBBI'`` (0, sysid, phase, seq);
* world -> emulator, delivery: the usual ``'<dd'`` (t_rx_start, t_deliver) + frame, in
  world time (the modem keeps its own clock); welcome: that header alone;
* world -> emulator, phase: :data:`PHASE` ``'<4sIdd'`` (:data:`TICK` or :data:`COLLECT`,
  seq, t, t_next) [s, world].

A frame of the world at ``t`` with emulator nodes: deliveries due by ``t``, then TICK (the
emulator writes every line due by ``t`` to its host and acks), sensors to the daemons and
their answers, then COLLECT (the emulator reads what its host wrote, answers it, sends
every transmission that starts before ``t_next`` and acks), then the world takes the
transmissions. Every datagram starting with a 0 byte is control (no sysid is 0).
"""

from __future__ import annotations

import struct

from medusa_onboard.links.run_token import TOKEN_LEN

EMU_MARK = 0xE5
EMU_HELLO = struct.Struct(f"<BB{TOKEN_LEN}sB")
ACK = struct.Struct("<BBBI")
PHASE = struct.Struct("<4sIdd")
TICK = b"TICK"
COLLECT = b"COLL"
PHASE_CODES = {TICK: 1, COLLECT: 2}


def emu_hello(sysid: int, token: bytes | None) -> bytes:
    return EMU_HELLO.pack(0, sysid, token or bytes(TOKEN_LEN), EMU_MARK)


def is_emu_hello(data: bytes) -> bool:
    return len(data) == EMU_HELLO.size and data[0] == 0 and data[-1] == EMU_MARK


def ack(sysid: int, phase: bytes, seq: int) -> bytes:
    return ACK.pack(0, sysid, PHASE_CODES[phase], seq)


def is_ack(data: bytes) -> bool:
    return len(data) == ACK.size and data[0] == 0


def phase(which: bytes, seq: int, t: float, t_next: float) -> bytes:
    return PHASE.pack(which, seq, t, t_next)


def parse_phase(data: bytes) -> tuple[bytes, int, float, float] | None:
    """(TICK or COLLECT, seq, t, t_next) of a phase datagram, None for anything else."""
    if len(data) != PHASE.size or data[:4] not in PHASE_CODES:
        return None
    return PHASE.unpack(data)
