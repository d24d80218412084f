<?xml version="1.0"?>
<mavlink>
  <!-- MEDUSA range-only formation control: messages carried by the acoustic modems.
       Private id range 43000-49999. Keep every frame at most 15 bytes unsigned (the reply 16 with its crab, 18 with its lateness; the ping 16 with its depth; the leader frame 17 without a crab, 18 with)
       (10 header + payload with trailing zeros truncated + 2 CRC): a frame costs
       8 * bytes / bit_rate seconds of airtime on a link of a few hundred bit/s.
       New fields go behind <extensions/>: CRC_EXTRA and old readers stay valid, and a
       zero extension costs no byte on the wire. -->
  <include>common.xml</include>
  <enums>
    <enum name="MEDUSA_FOLLOWER_MODE">
      <description>Mode of the follower's safety state machine: the status field of MEDUSA_RANGE_PING and the follower's HEARTBEAT custom_mode.</description>
      <entry value="0" name="MEDUSA_FOLLOWER_MODE_UNKNOWN"><description>Not reported (a ping without the status field).</description></entry>
      <entry value="1" name="MEDUSA_FOLLOWER_MODE_WAITING"><description>No range used yet; thrusters off.</description></entry>
      <entry value="2" name="MEDUSA_FOLLOWER_MODE_ACQUIRING"><description>Ranges coming, not yet in formation; formation law running.</description></entry>
      <entry value="3" name="MEDUSA_FOLLOWER_MODE_IN_FORMATION"><description>Estimated errors within tolerance, both leaders heard.</description></entry>
      <entry value="4" name="MEDUSA_FOLLOWER_MODE_DEGRADED"><description>One leader's ranges stale: formation kept on what remains, slower.</description></entry>
      <entry value="5" name="MEDUSA_FOLLOWER_MODE_LOST"><description>Both leaders stale or the estimate inconsistent: stopped, or holding heading at a safe speed.</description></entry>
      <entry value="6" name="MEDUSA_FOLLOWER_MODE_RECOVERING"><description>Ranges back after lost or degraded, not yet in formation.</description></entry>
      <entry value="7" name="MEDUSA_FOLLOWER_MODE_ABORT"><description>Stopped for good (surface).</description></entry>
      <entry value="8" name="MEDUSA_FOLLOWER_MODE_HOLD"><description>Hold commanded by the ground station: thrusters off, ranging goes on, until resumed (MAV_CMD_DO_PAUSE_CONTINUE p1 = 1) or aborted.</description></entry>
    </enum>
    <enum name="MEDUSA_LEADER_MODE">
      <description>Mode of a leader: its HEARTBEAT custom_mode.</description>
      <entry value="0" name="MEDUSA_LEADER_MODE_UNKNOWN"><description>Not reported.</description></entry>
      <entry value="1" name="MEDUSA_LEADER_MODE_WAITING"><description>No position fix yet; thrusters off.</description></entry>
      <entry value="2" name="MEDUSA_LEADER_MODE_FOLLOWING"><description>Coordinated path following.</description></entry>
      <entry value="3" name="MEDUSA_LEADER_MODE_PAUSED"><description>Holding on the path while the follower is lost.</description></entry>
      <entry value="4" name="MEDUSA_LEADER_MODE_DONE"><description>End of the path reached; thrusters off.</description></entry>
      <entry value="5" name="MEDUSA_LEADER_MODE_ABORT"><description>Abort commanded by the ground station: thrusters off for good.</description></entry>
    </enum>
    <enum name="MAV_CMD">
      <entry value="43100" name="MAV_CMD_MEDUSA_SET_FORMATION_SIDE" hasLocation="false" isDestination="false">
        <description>Set the side d of the formation's triangle, at once: the follower's formation law and estimator, the leaders' offsets (+-d/2) from the centre path. Answered by COMMAND_ACK; refused (DENIED) out of the bounds of the FORM_D parameter or unsigned.</description>
        <param index="1" label="d" units="m" minValue="0">Side of the triangle.</param>
        <param index="2" reserved="true" default="0"/>
        <param index="3" reserved="true" default="0"/>
        <param index="4" reserved="true" default="0"/>
        <param index="5" reserved="true" default="0"/>
        <param index="6" reserved="true" default="0"/>
        <param index="7" reserved="true" default="0"/>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="43000" name="MEDUSA_RANGE_PING">
      <description>Acoustic two-way ranging request from the follower (AUV) to one leader. The follower time-stamps the start of its transmission; the addressed leader answers with MEDUSA_RANGE_REPLY after a fixed turnaround time, and the follower computes the range as c * ((t_rx - t_tx) - turnaround) / 2. Other nodes ignore a ping not addressed to them.</description>
      <field type="uint8_t" name="target_system">System ID of the leader that must reply; 0 = every leader replies, each after its own delay (ranging schemes broadcast and owtt); the pinger's own system ID = a status frame nobody answers (owtt: the follower's mode and depth only).</field>
      <field type="uint8_t" name="seq">Ranging sequence number chosen by the pinging node, echoed in the reply to pair it with this ping (wraps at 256). Independent of the MAVLink packet sequence.</field>
      <extensions/>
      <field type="uint8_t" name="status" enum="MEDUSA_FOLLOWER_MODE">Pinging follower's mode (low nibble, MEDUSA_FOLLOWER_MODE; high nibble reserved, 0): how the submerged vehicle's state reaches the surface.</field>
      <field type="uint8_t" name="depth" units="m">Pinging follower's depth (pressure sensor, positive down) in 0.25 m steps: 0 = not sent (a surface vehicle, or no valid reading; costs no byte), else 1 + round(depth / 0.25), saturated at 255: 0 .. 63.5 m, resolution 0.25 m (within 0.125 m), a depth above the surface sent as 0 m.</field>
    </message>
    <message id="43001" name="MEDUSA_RANGE_REPLY">
      <description>Answer of a leader to a MEDUSA_RANGE_PING addressed to it, sent a fixed turnaround time after the ping was received. Carries the leader's heading piggybacked in one byte, so that the follower can estimate the formation heading without extra transmissions.</description>
      <field type="uint8_t" name="target_system">System ID of the node whose ping is answered.</field>
      <field type="uint8_t" name="seq">Ranging sequence number copied from the ping being answered.</field>
      <field type="uint8_t" name="heading">Heading of the replying leader in steps of 360/256 deg (1.40625 deg): 0 = north, increasing clockwise seen from above (64 = east), rounded to the nearest step and wrapped to 0..255.</field>
      <extensions/>
      <field type="int8_t" name="crab">Leader's crab angle, its heading minus its path's tangent heading low-passed, in steps of 0.25 deg (+ = heading clockwise of the path), saturated at +-127 steps; 0 when not sent.</field>
      <field type="uint16_t" name="late" units="10us">How late the reply started after its nominal instant (the ping's reception start plus the turnaround), in 10 us steps, as the leader's modem driver measured it at the transmission: the follower subtracts it from the round trip. 0 on modems that start the reply exactly (the simulated channel; synchronous instant messages on the modem's own clock; costs no byte). 65535 = 655.35 ms or later, or unknown: the range is discarded.</field>
    </message>
    <message id="43002" name="MEDUSA_COORDINATION">
      <description>Coordination state of a leader on the surface radio (not the acoustic link): the sender's centre-path parameter gamma at its vehicle time, broadcast to the other leader(s) for event-triggered coordinated path following. The sender is the frame's system id.</description>
      <field type="uint64_t" name="time_usec" units="us">Sender's vehicle time of the value (simulated time in SITL).</field>
      <field type="float" name="gamma" units="m">Centre-path parameter: arc length along the formation's centre path.</field>
      <extensions/>
      <field type="uint8_t" name="pause_vote">1 = the sender finds the follower lost and votes to pause on the path; 0 = it does not. The leaders pause only when both vote (a leader that has not heard the other decides alone).</field>
    </message>
    <message id="43003" name="MEDUSA_LEADER_FRAME">
      <description>A leader's scheduled acoustic frame (ranging scheme owtt): sent exactly at the start of its slot of the schedule on GNSS time, which the slot number dates, so that a listening follower measures a one-way pseudo-range from its reception start; carries what the follower's formation heading and path progress need. The sender is the frame's system id.</description>
      <field type="uint16_t" name="slot">Leader slot number of the schedule modulo 65536 (at 1 s slots a wrap every 18 hours): the follower resolves the wrap with its own clock.</field>
      <field type="uint8_t" name="heading">Heading of the leader as MEDUSA_RANGE_REPLY's heading (360/256 deg steps, 0 = north, clockwise).</field>
      <field type="int8_t" name="crab">Leader's crab angle as MEDUSA_RANGE_REPLY's crab (0.25 deg steps, saturated at +-127); 0 when not sent.</field>
      <field type="uint16_t" name="progress" units="dm">Centre-path parameter gamma of the sender in 0.1 m steps, saturated at 65535 (6553.5 m).</field>
    </message>
  </messages>
</mavlink>
