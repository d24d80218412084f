"""The acoustic link protocol (paper Fig. 3, "acoustic modem" messages and ranging): pure.

``messages`` (the MAVLink 2 acoustic codec: range ping, range reply with the piggybacked
heading byte; packet-by-packet parsing that counts and drops garbage), ``ranging`` (TDMA
two-way ranging: the follower as master, the leaders as responders), ``schemes`` and
``owtt_schedule`` (a fleet's ranging schemes: tdma shared by K followers, broadcast with
the leaders' own reply delays, owtt on GNSS time). The generated dialect
itself is ``medusa_onboard.dialect``, beside this floor.

No I/O and no clock. Imports: ``medusa_onboard.common`` and ``medusa_onboard.dialect``.
"""
