<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for the MOSTS graph on one computer: UDP over the loopback interface
  only, no shared-memory transport. Use it with
    export FASTRTPS_DEFAULT_PROFILES_FILE=<this file>
    export ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT
  (with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps replaces the transports by
  its own shared memory + UDP pair). tools/env.sh sets both.

  Why: with Fast DDS 2.14's shared-memory transport a process killed while another writes
  to it leaves its port's interprocess mutex locked, and every synchronous publish() to
  it then waits ~1 s per attempt (boost::interprocess timed lock in
  SharedMemManager::Port::try_push): after the plant was SIGKILLed the shift controller
  stalled 1-3 s in publish(), where it must command HOLD within 100 ms.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>mosts_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- participants (processes) found on this host by unicast discovery -->
        <maxInitialPeersRange>64</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="mosts_localhost_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>mosts_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
