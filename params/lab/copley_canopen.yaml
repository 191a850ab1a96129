# Lab: the Copley Accelnet over CANopen (CiA 402, interpolated position mode, PVT).
#   sudo ip link set can0 up type can bitrate 1000000
#   terrain-jump launch lab --params params/lab/copley_canopen.yaml
#   terrain-jump jump --height 0.06 --terrain poppy_seeds
# Applied after params/executor_node.yaml. Every key is checked before anything starts.
executor_node:
  ros__parameters:
    plugin: copley
    terrain: poppy_seeds
    copley:
      transport: canopen
      # python-can interface and channel of the bus (socketcan on can0 for a USB-CAN
      # adapter under Linux; udp_multicast and a group for the simulated drive).
      can_interface: socketcan
      can_channel: can0
      # [-] the drive's CANopen node id (its address switch).
      node_id: 1
      # [bit/s] the bus bitrate (set on the interface; used by the link check).
      bitrate: 1000000
      # [-] share of the bus other nodes' traffic takes, for the link check.
      bus_load: 0.0
      # [ms] heartbeat period the drive is set to produce, and when it is late.
      heartbeat_ms: 20
      heartbeat_timeout_s: 0.25
      # [counts/m] encoder counts per metre of actuator travel.
      counts_per_m: 1000000.0
      # [ms] PVT segment time (whole ms).
      segment_ms: 10
