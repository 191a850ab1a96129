# Profile sim-copley-serial: the copley driver over RS-232 ASCII against the simulated
# drive on a pty. Applied after each node's own file (params/executor_node.yaml,
# params/copley_drive_sim.yaml), before `terrain-jump launch ... --params FILE`.
executor_node:
  ros__parameters:
    plugin: copley
    # [s] above copley.reply_timeout_s: a late reply is the driver's error, not a stall.
    watchdog_timeout_s: 1.0
    copley:
      transport: serial
      # The drive-sim's symlink to its pty, in the run directory (both nodes run there).
      port: copley_drive.pty
      # [bit/s] opened at the drive's power-on 9600, switched with r0x90.
      baud: 115200
      counts_per_m: 1000000.0
      # [ms] 10 ms segments: the 32-slot buffer holds 320 ms.
      segment_ms: 10
      # [s] The simulated drive is a Python process that also integrates the plant and
      # runs DDS: on a loaded machine a reply can be late. Longer waits here (and the
      # executor's watchdog above them); the buffer's 320 ms of lead still has to hold.
      reply_timeout_s: 0.4
copley_drive_sim:
  ros__parameters:
    transport: serial
    port_link: copley_drive.pty
    baud: 9600
    counts_per_m: 1000000.0
