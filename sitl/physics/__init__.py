"""The physics of the simulated sea: pure models, stepped by the world.

``dynamics`` (MEDUSA 3-DOF surge/sway/yaw dynamics with the thrusters of
``medusa_onboard.control.vehicle_model``), ``channel`` (the acoustic channel: travel time,
noise, multipath outliers, losses, corruption, range).

Imports: ``medusa_onboard`` floors up to ``roles``; nothing else of ``sitl``.
"""
