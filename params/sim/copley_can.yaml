# Profile sim-copley-can: the copley driver over CANopen (CiA 402) against the simulated
# drive on python-can's udp_multicast bus (processes of this machine; a multicast group as
# the channel). Applied after each node's own file, before --params FILE (which can give
# both a group of their own: copley.can_channel and the drive-sim's can_channel).
executor_node:
  ros__parameters:
    plugin: copley
    copley:
      transport: canopen
      can_interface: udp_multicast
      can_channel: 239.74.163.2
      node_id: 1
      bitrate: 1000000
      counts_per_m: 1000000.0
      segment_ms: 10
copley_drive_sim:
  ros__parameters:
    transport: canopen
    can_interface: udp_multicast
    can_channel: 239.74.163.2
    node_id: 1
    bitrate: 1000000
    counts_per_m: 1000000.0
