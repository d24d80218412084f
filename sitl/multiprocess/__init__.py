"""The multi-process SITL (``medusa-sitl run``): real daemons against a world process.

``run`` (the orchestrator: starts the world and the three ``medusa-onboard`` daemons,
watches them, stops every child), ``world_process`` (the world as a process that owns
simulated time), ``acoustic_link`` (the acoustic channel served over UDP to the simulated
modems), ``hil_world`` (the world end of each vehicle's HIL link).

Imports: ``sitl.results``, ``sitl.world``, ``sitl.mission``, ``sitl.physics`` and
``medusa_onboard``; never the in-process shell or the CLI.
"""
