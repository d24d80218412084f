"""The names of the daemon's two link profiles (``--profile``).

``sim``: SITL, HIL lockstep with the world process, simulated modem, radio through the
world's relay; ``hardware``: serial MAVLink to the low-level controller, serial or CAN
modem, UDP radio. Only names live here, so that the command line can list them without
importing pydantic or any link (see :mod:`medusa_onboard.daemon.vehicle_config`).
"""

SIM, HARDWARE = "sim", "hardware"
PROFILES = (SIM, HARDWARE)
