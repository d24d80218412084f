"""The onboard daemon (``medusa-onboard``): one asyncio process per vehicle.

It wires a role core (``medusa_onboard.roles``) to the links (``medusa_onboard.links``): the
vehicle interface, the acoustic modem driver, the surface radio and the GCS telemetry, and
writes the logs (``logs``: ``.tlog``, JSON lines, CSV). ``vehicle_config`` holds the
per-vehicle TOML config and its two profiles (``sim``, ``hardware``).

The top floor: it may import every floor below; nothing of this project imports it.
"""
