"""The UDP ports of a SITL run: one derivation, used by the daemon and the world.

Port layout of a SITL run with base port ``B`` (:func:`sim_ports`; one block of 10 ports per
system id, the block of id 0 for the world, so a run of vehicles with ids up to ``n`` uses
``B .. B + 10 (n + 1) - 1`` (:func:`run_block`; 40 ports for ids 1..3, every mission without
a fleet) and two runs whose bases differ by the larger block never share a port). Blocks go
by id, not by the vehicle's place in the fleet: a daemon needs only its own id and ``B``
to know its ports, whatever the rest of the mission (compact ids keep the block small):

====================  =====================  ==========================================
port                  who binds it           what
====================  =====================  ==========================================
B + 2                 world                  acoustic link server (SimulatedModemConfig.world_port)
B + 3                 world                  surface radio relay (latency, loss)
B + 4                 GCS / medusa-monitor   GCS endpoint when ``gcs.follow_port_base``
B + 10 s              world                  HIL link, world end (``hil_ports``)
B + 10 s + 1          vehicle s              HIL link, vehicle end
B + 10 s + 3          vehicle s (leaders)    surface radio
B + 10 s + 4          vehicle s              GCS link, our end, when ``gcs.follow_port_base``
B + 10 s + 5 (TCP)    modem emulator s       emulated EvoLogics S2C's AT server (``[sitl]
                                             modem = "evologics"``)
====================  =====================  ==========================================

The simulated modem binds an ephemeral port (the world learns it from the modem's hello).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from medusa_onboard.links.vehicle.config import PORT_STRIDE, hil_ports

# offsets inside the world's block (system id 0) and inside a vehicle's block
ACOUSTIC_WORLD_OFFSET = 2
RADIO_RELAY_OFFSET = 3
GCS_MONITOR_OFFSET = 4
VEHICLE_RADIO_OFFSET = 3
VEHICLE_GCS_OFFSET = 4
VEHICLE_MODEM_OFFSET = 5


def run_block(vehicle_ids: Iterable[int]) -> int:
    """How many ports a SITL run of ``vehicle_ids`` uses from its base ``B``: the world's
    block (id 0) and one block per id up to the largest, ``10 (max id + 1)``."""
    return PORT_STRIDE * (max(vehicle_ids, default=0) + 1)


@dataclass(frozen=True)
class SimPorts:
    """UDP ports (all on 127.0.0.1) of vehicle ``sysid`` in a SITL run with base ``base``."""

    base: int
    sysid: int
    hil_world: int
    hil_vehicle: int
    acoustic_world: int
    radio_relay: int
    radio: int
    gcs_monitor: int
    gcs_local: int
    modem_tcp: int  # TCP: the emulated S2C of this vehicle (its AT server)

    def all(self) -> tuple[int, ...]:
        """Every port of this vehicle and of the world's block it talks to."""
        return (self.hil_world, self.hil_vehicle, self.acoustic_world, self.radio_relay,
                self.radio, self.gcs_monitor, self.gcs_local, self.modem_tcp)


def sim_ports(base: int, sysid: int) -> SimPorts:
    """The one derivation of every SITL port from the base port and the system id.

    Raises ValueError if a port falls outside 1..65535.
    """
    world_port, vehicle_port = hil_ports(base, sysid)
    block = base + PORT_STRIDE * sysid
    ports = SimPorts(
        base=base,
        sysid=sysid,
        hil_world=world_port,
        hil_vehicle=vehicle_port,
        acoustic_world=base + ACOUSTIC_WORLD_OFFSET,
        radio_relay=base + RADIO_RELAY_OFFSET,
        radio=block + VEHICLE_RADIO_OFFSET,
        gcs_monitor=base + GCS_MONITOR_OFFSET,
        gcs_local=block + VEHICLE_GCS_OFFSET,
        modem_tcp=block + VEHICLE_MODEM_OFFSET,
    )
    if not all(1 <= p <= 65535 for p in ports.all()):
        raise ValueError(f"base port {base} with sysid {sysid} gives ports outside 1..65535")
    return ports
