"""An emulated EvoLogics S2C acoustic modem for the SITL and the lab (issue 18).

- :mod:`sitl.emulator.clock`: the modem's own clock (offset, drift, microseconds);
- :mod:`sitl.emulator.air`: its frames on the SITL's acoustic channel;
- :mod:`sitl.emulator.modem`: the modem itself, pure: AT lines in, lines and
  transmissions out, receptions in, all on a given (world) time;
- :mod:`sitl.emulator.wire`: the lockstep exchange with the world's acoustic link;
- :mod:`sitl.emulator.lockstep`: one modem as a process of ``medusa-sitl run``;
- :mod:`sitl.emulator.realtime`: N modems over the channel on the wall clock (``medusa-sitl
  emulate``), for a lab's own host and for the benchmark.

Its floor (pyproject.toml, import-linter): below ``multiprocess`` (whose world speaks its
wire format and whose orchestrator starts it as a process) and above ``results``, so it
can use the mission and the physics (the channel) but never the world loop or the shells.
"""
