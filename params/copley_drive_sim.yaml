# Parameters of the simulated Copley drive node (terrain_jump.ros.rig_sim, executable
# copley_drive_sim of executor_node) that the sim-copley-serial and sim-copley-can
# profiles run as the executor's drive; params/sim/copley_*.yaml set its transport.
# It moves the simulated rig and is the rig's camera on /rod_track. Every key is
# terrain_jump.ros.parameters.COPLEY_DRIVE_SIM_PARAMETERS; all read-only.
copley_drive_sim:
  ros__parameters:
    # serial: Copley's ASCII protocol on a pseudo-terminal; canopen: CiA 402 on a
    # python-can bus.
    transport: serial
    # serial: the symlink made to the pty (relative: in the launch run's directory,
    # where the executor's copley.port finds it).
    port_link: copley_drive.pty
    # [bit/s] serial: the drive's power-on rate (the driver switches with r0x90).
    baud: 9600
    # canopen: python-can interface and channel (a multicast group), node id, bitrate.
    can_interface: udp_multicast
    can_channel: 239.74.163.2
    node_id: 1
    bitrate: 1000000
    # [counts/m] as the executor's copley.counts_per_m.
    counts_per_m: 1000000.0
    # [-] PVT buffer slots (an Accelnet has 32).
    buffer_depth: 32
    # [Hz] the rig is advanced to the drive's clock this often; also the camera's rate.
    servo_rate_hz: 1000.0
    # The terrain the simulated rig stands on (as the executor's terrain).
    terrain: poppy_seeds
    # Directory with robot.yaml and terrains/; "" = this repository's params/.
    params_dir: ""
    # [Hz] batches per second on /rod_track.
    camera_batch_rate_hz: 50.0
    # Written in the run directory once the drive answers; the launcher starts the
    # executor after it.
    ready_file: copley_drive_sim.ready
