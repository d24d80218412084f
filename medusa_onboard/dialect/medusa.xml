<?xml version="1.0"?>
<mavlink>
  <!-- MEDUSA range-only formation control: messages carried by the acoustic modems.
       Private id range 43000-49999. Keep every frame at most 15 bytes unsigned
       (10 header + payload with trailing zeros truncated + 2 CRC): a frame costs
       8 * bytes / bit_rate seconds of airtime on a link of a few hundred bit/s. -->
  <include>common.xml</include>
  <messages>
    <message id="43000" name="MEDUSA_RANGE_PING">
      <description>Acoustic two-way ranging request from the follower (AUV) to one leader. The follower time-stamps the start of its transmission; the addressed leader answers with MEDUSA_RANGE_REPLY after a fixed turnaround time, and the follower computes the range as c * ((t_rx - t_tx) - turnaround) / 2. Other nodes ignore a ping not addressed to them.</description>
      <field type="uint8_t" name="target_system">System ID of the leader that must reply.</field>
      <field type="uint8_t" name="seq">Ranging sequence number chosen by the pinging node, echoed in the reply to pair it with this ping (wraps at 256). Independent of the MAVLink packet sequence.</field>
    </message>
    <message id="43001" name="MEDUSA_RANGE_REPLY">
      <description>Answer of a leader to a MEDUSA_RANGE_PING addressed to it, sent a fixed turnaround time after the ping was received. Carries the leader's heading piggybacked in one byte, so that the follower can estimate the formation heading without extra transmissions.</description>
      <field type="uint8_t" name="target_system">System ID of the node whose ping is answered.</field>
      <field type="uint8_t" name="seq">Ranging sequence number copied from the ping being answered.</field>
      <field type="uint8_t" name="heading">Heading of the replying leader in steps of 360/256 deg (1.40625 deg): 0 = north, increasing clockwise seen from above (64 = east), rounded to the nearest step and wrapped to 0..255.</field>
    </message>
    <message id="43002" name="MEDUSA_COORDINATION">
      <description>Coordination state of a leader on the surface radio (not the acoustic link): the sender's centre-path parameter gamma at its vehicle time, broadcast to the other leader(s) for event-triggered coordinated path following. The sender is the frame's system id.</description>
      <field type="uint64_t" name="time_usec" units="us">Sender's vehicle time of the value (simulated time in SITL).</field>
      <field type="float" name="gamma" units="m">Centre-path parameter: arc length along the formation's centre path.</field>
    </message>
  </messages>
</mavlink>
