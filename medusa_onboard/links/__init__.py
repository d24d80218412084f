"""Links: every I/O a vehicle has, each an interface with simulated and real implementations.

``modem/`` (acoustic modem drivers: the base abstraction, then simulated, serial, CAN),
``vehicle/`` (the vehicle interface: HIL lockstep for SITL, MAVLink to the low-level
controller on hardware), ``radio`` (the leaders' surface radio), ``gcs/`` (the ground
station link: telemetry, parameters, commands), ``signing`` (MAVLink 2 signing: key
files, our frame verifier, the signer's set-up), ``datagram`` (the one non-blocking UDP
endpoint they all use).

Imports: ``roles.core_io`` (the data they carry), the pure floors, ``common`` and
``dialect``; never the daemon above.
"""
