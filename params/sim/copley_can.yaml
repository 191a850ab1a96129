# Profile sim-copley-can: the copley driver over CANopen (CiA 402) against the simulated
# drive on python-can's udp_multicast bus (processes of this machine; a multicast group as
# the channel). Applied after each node's own file, before --params FILE (which can give
# both a group of their own: copley.can_channel and the drive-sim's can_channel).
executor_node:
  ros__parameters:
    plugin: copley
    # [s] above copley.reply_timeout_s: a late reply is the driver's error, not a stall.
    watchdog_timeout_s: 1.0
    copley:
      transport: canopen
      can_interface: udp_multicast
      can_channel: 239.74.163.2
      node_id: 1
      bitrate: 1000000
      counts_per_m: 1000000.0
      segment_ms: 10
      # [s] The simulated drive is a Python process that also integrates the plant and
      # runs DDS: on a loaded machine its SDO replies have been seen to take over 0.2 s.
      # Longer waits here (and the executor's watchdog above them); the buffer's 320 ms
      # of lead still has to hold, so a slower link still fails the jump.
      reply_timeout_s: 0.4
      heartbeat_timeout_s: 0.6
copley_drive_sim:
  ros__parameters:
    transport: canopen
    can_interface: udp_multicast
    can_channel: 239.74.163.2
    node_id: 1
    bitrate: 1000000
    counts_per_m: 1000000.0
