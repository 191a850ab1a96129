<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for a node process that a test kills with SIGKILL (suite_support.
     SHORT_LEASE_ENV): a participant that dies without saying goodbye leaves the other
     participants' graph when its lease runs out, 20 s by default; 2 s here. Only the
     lease changes: transports, domain and ROS_AUTOMATIC_DISCOVERY_RANGE are as usual. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="short_lease" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseDuration><sec>2</sec><nanosec>0</nanosec></leaseDuration>
          <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
