"""Hardware plugins (not written yet: the executor issue).

What goes here: the plugin interface a drive implements (configure, activate,
write command segments, read state, deactivate, emergency stop), the component
that owns its lifecycle, the registry of plugins found through the
``terrain_jump.hardware`` entry-point group, the conformance tests a lab's plugin
runs, the ``sim`` rig, the ``copley`` driver and the ros2_control bridge.
ROS-free.
"""
