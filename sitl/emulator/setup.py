"""An emulated modem from a mission: one place for what the mission decides about it.

The modem of vehicle ``sysid`` has local address ``sysid`` (what ``AT?AL`` reads before the
host sets anything), the mission's nominal sound speed (``AT?CA``), the loudest-but-one
source level (``AT?L`` 1), its clock's offset and drift from ``[sitl.evologics]``, and the
channel's airtime (``8 n / bit_rate`` for an ``n``-byte payload, as for a simulated modem);
it powers up in command mode unless ``data_mode`` (``ATO`` / ``ATC`` switch).
"""

from __future__ import annotations

from sitl.emulator.clock import ModemClock
from sitl.emulator.modem import ModemSettings, S2CModem
from sitl.mission import Mission

DEFAULT_SOURCE_LEVEL = 1


def modem_for(m: Mission, sysid: int, data_mode: bool = False) -> S2CModem:
    """The emulated S2C of vehicle ``sysid`` in mission ``m`` (see the module docstring)."""
    evo = m.sitl.evologics
    clock = ModemClock(evo.clock_offset.get(sysid, 0.0), evo.clock_drift_ppm.get(sysid, 0.0))
    settings = ModemSettings(address=sysid, sound_speed=round(m.channel.sound_speed),
                             source_level=DEFAULT_SOURCE_LEVEL)
    bit_rate = m.channel.bit_rate
    return S2CModem(settings, clock, lambda n: 8.0 * n / bit_rate, command_only=False,
                    data_mode=data_mode, boot_time=evo.boot_time,
                    ack_timeout=evo.ack_timeout)
