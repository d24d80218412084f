"""Role cores: the follower and the leaders, deterministic, behind one event interface.

``core_io`` (the events and outputs: navigation samples, packets, radio messages, ticks),
``follower`` (ranging master, range and outlier filters, formation law, inner loops;
its configuration, heading, commands and telemetry in ``follower_*``),
``leader`` (ranging responder, path following, coordination, inner loops), ``plan`` (the
onboard part of a mission: d, speed, path, ranging, core tuning; shared by simulator and
daemon), ``modes`` (the state machines), ``commands`` (an operator's commands and the
cores' answers), ``params`` (the tuning a ground station may read and set).

The same objects run in the in-process simulator and in the daemon. No I/O and no clock.
Imports: the pure floors below (``estimation``, ``control``, ``guidance``, ``acoustics``)
and ``common``.
"""
