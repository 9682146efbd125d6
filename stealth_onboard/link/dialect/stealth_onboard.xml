<?xml version="1.0"?>
<!--
  stealth-onboard private MAVLink dialect.
  Extends common.xml with THREAT_REPORT (id 62000), a radar threat observation sent from a
  ground or airborne sensor to the companion computer, and LOCKSTEP_STEP / LOCKSTEP_DONE
  (62010, 62011), the lock-step replay's shared simulation clock. See docs/protocol.md.
  Python code is generated from this file at first use (stealth_onboard.link.dialect);
  never commit generated code.
-->
<mavlink>
  <include>common.xml</include>
  <version>3</version>
  <dialect>0</dialect>
  <enums>
    <enum name="THREAT_KIND">
      <description>What a THREAT_REPORT says about the threat it names.</description>
      <entry value="0" name="THREAT_KIND_KNOWN">
        <description>A threat known before the flight (or already reported); position and radar constants are (re)stated.</description>
      </entry>
      <entry value="1" name="THREAT_KIND_POPUP">
        <description>A pop-up threat detected in flight; the receiver should replan around it.</description>
      </entry>
      <entry value="2" name="THREAT_KIND_WITHDRAWN">
        <description>The threat with this threat_id no longer exists (switched off, destroyed, moved away).</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="62000" name="THREAT_REPORT">
      <description>A radar threat observation. The single-radar detection probability model is P_t = 1 / (1 + (c2 * R^4 / sigma)^c1), with R the slant range in m and sigma the radar cross section in m^2. Reports are idempotent per (sender, threat_id): the one with the highest seq wins.</description>
      <field type="uint64_t" name="time_observed_usec" units="us">Time the threat was observed (UNIX epoch).</field>
      <field type="uint32_t" name="threat_id">Threat identifier, unique per sender.</field>
      <field type="uint32_t" name="seq">Report sequence number per sender, incremented for every report; a receiver drops reports with a seq not greater than the last one seen for that threat_id.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude of the radar (WGS84).</field>
      <field type="int32_t" name="lon" units="degE7">Longitude of the radar (WGS84).</field>
      <field type="float" name="alt" units="m">Altitude of the radar (AMSL).</field>
      <field type="float" name="c1">Radar constant c1 (dimensionless exponent) of the detection model.</field>
      <field type="float" name="c2" units="m^-2">Radar constant c2 of the detection model.</field>
      <field type="uint8_t" name="kind" enum="THREAT_KIND">Known, pop-up or withdrawn.</field>
      <extensions/>
      <field type="float" name="radius_m" units="m">Nominal detection range, 0 if unknown.</field>
      <field type="char[16]" name="name">Human-readable name, NUL padded.</field>
    </message>
    <message id="62010" name="LOCKSTEP_STEP">
      <description>Lock-step simulation (replays only): the simulation clock's owner (the simulated vehicle) has advanced to time_usec and sent every message due up to it; the receiver handles what it has received, does its own work for this time and answers LOCKSTEP_DONE with the same step. The owner does not advance before every participant has answered. Repeated unchanged when no answer comes.</description>
      <field type="int64_t" name="time_usec" units="us">Simulation time of this step (negative before the scenario's t = 0).</field>
      <field type="uint32_t" name="step">Step number, +1 per step.</field>
      <field type="uint8_t" name="target_system">System ID of the participant (0: any).</field>
      <field type="uint8_t" name="target_component">Component ID of the participant (0: any).</field>
    </message>
    <message id="62011" name="LOCKSTEP_DONE">
      <description>A participant of a lock-step simulation has finished its work for the step (everything it sends for this step was sent before this message).</description>
      <field type="uint32_t" name="step">The step of the LOCKSTEP_STEP answered.</field>
      <field type="uint8_t" name="target_system">System ID of the clock's owner.</field>
      <field type="uint8_t" name="target_component">Component ID of the clock's owner.</field>
    </message>
  </messages>
</mavlink>
