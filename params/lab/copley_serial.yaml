# Lab: the Copley Accelnet over RS-232 (ASCII protocol).
#   terrain-jump launch lab --params params/lab/copley_serial.yaml
#   terrain-jump jump --height 0.06 --terrain poppy_seeds
# Applied after params/executor_node.yaml (which keeps terrain, watchdog, batch rates).
# Every key is checked before anything starts (the executor's table: its own and
# copley.* = terrain_jump.hardware.copley.plugin.CopleyDrive.PARAMETERS).
executor_node:
  ros__parameters:
    plugin: copley
    # The terrain the rig stands on today (plans for another are refused).
    terrain: poppy_seeds
    copley:
      transport: serial
      # The serial device of the drive's RS-232 port (a USB adapter: /dev/ttyUSB0;
      # a fixed name: /dev/serial/by-id/...).
      port: /dev/ttyUSB0
      # [bit/s] the rate to run at: the port opens at the drive's power-on 9600 and
      # switches with r0x90 (9600, 19200, 38400, 57600 or 115200).
      baud: 115200
      # [counts/m] encoder counts per metre of actuator travel (the rig's encoder and
      # screw lead: measure it, it scales every command).
      counts_per_m: 1000000.0
      # [ms] PVT segment time (whole ms, 1-255); 10 ms: the 32-slot buffer holds 320 ms.
      segment_ms: 10
      # [s] no reply this long beyond its bytes' time on the wire: the drive stopped answering.
      reply_timeout_s: 0.2
