"""The multi-process SITL (``medusa-sitl run``): real daemons against a world process.

``run`` (the orchestrator: starts the world and a ``medusa-onboard`` daemon per vehicle,
collects and scores what they wrote), ``supervisor`` (its watch over the processes: process
faults, deaths, the watchdog, signals) and ``children`` (a child process in its own process
group); ``world_process`` (the world as a process that owns simulated time), its
``orchestrator_link`` and the ``protocol`` of lines between the two, ``fault_plan`` (the
kill / stall / world_freeze schedule in simulated time), ``tables`` (CSV written as the run
goes, read back whatever happened), ``acoustic_link`` (the acoustic channel served over UDP
to the simulated modems), ``hil_world`` (the world end of each vehicle's HIL link).

Imports: ``sitl.results``, ``sitl.world``, ``sitl.mission``, ``sitl.faults``,
``sitl.physics`` and ``medusa_onboard``; never the in-process shell or the CLI.
"""
