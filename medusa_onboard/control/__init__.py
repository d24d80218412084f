"""Control (paper Fig. 3, the "formation controller" and "inner loops" blocks): pure.

``formation`` (eps, delta, the PI speed law on the common mode and the saturated heading
law on the differential mode), ``inner_loops`` (surge and yaw loops, thrust allocation),
``vehicle_model`` (the MEDUSA parameters and the one thruster model that the allocation
inverts and the simulated world applies).

No I/O and no clock. Imports: ``medusa_onboard.common`` only.
"""
