"""The onboard daemon (``medusa-onboard``): one asyncio process per vehicle.

It wires a role core (``medusa_onboard.roles``) to the links (``medusa_onboard.links``): the
vehicle interface, the acoustic modem driver, the surface radio and the GCS telemetry, and
writes the logs. Modules, from the command line down:

- ``cli``: arguments and their checks, exit codes, ``main()`` (the console script and
  ``python -m medusa_onboard.daemon``); imports only the standard library at load time;
- ``profiles``: the profile names (``sim``, ``hardware``);
- ``vehicle_config``: the per-vehicle TOML config and its profiles, resolved to settings;
- ``role_core``: settings, plan and role core of a run (everything before any I/O);
- ``app``: :class:`~medusa_onboard.daemon.app.Daemon`, one run from start to stop event;
- ``link_set``: the links' lifecycle (open, close, up/down events, reports);
- ``loop``: the control loop (lockstep or real time, timeouts, error budget, signals);
- ``frame``: one control frame in the simulator's order;
- ``gcs_feed``: heartbeats and telemetry for the ground station;
- ``gcs_control``: the ground station's commands and parameters, run on the role core;
- ``logs``: ``.tlog``, JSON lines, CSV writers and one run's log files.

The top floor: it may import every floor below; nothing of this project imports it.
"""
