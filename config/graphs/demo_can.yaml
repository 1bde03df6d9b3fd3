# make demo-can: the J-3 configuration 1 rig (fixed end effector) on a CAN bus. force_profile
# plays f_c = 9 + 7 sin(2 pi t / 10) (J-3 Table 2b) -> winch_controller (controller (7), online
# spring estimate) -> canopen_bridge -> a CiA 402 drive in cyclic synchronous position mode,
# emulated on python-can's virtual bus in the bridge's process (reathm_sim's
# emulated_canopen_bridge: the bridge node with emulated drives; the clockspring, servo delay
# and load cell behind it: config/can/one_dof_emulated.yaml).
# On the rig: the same graph with package reathm_winch_driver, executable canopen_bridge,
# can.interface socketcan and the vendor's EDS (config/can/winch_drives.yaml).
reathm_launch:
  ros__parameters:
    graph:
      name: demo_can
      parameter_files: [../rigs/one_dof_rig.yaml, ../scenarios/demo_can_harmonic_force.yaml,
                        ../experiments/one_dof_graph.yaml, ../can/one_dof_emulated.yaml,
                        ../experiments/demo_can.yaml]
      nodes: [canopen_bridge, winch_controller, force_profile]
      until_exit: force_profile   # the profile ends the run after its 60 s
      recorder_realtime_priority: 20  # its DDS threads only: see barge_surge_decay.yaml
      canopen_bridge:
        realtime_priority: 40
        package: reathm_sim
        executable: emulated_canopen_bridge
        role: control
      winch_controller:
        realtime_priority: 35
        package: reathm_winch_driver
        executable: winch_controller
        role: control
      force_profile:
        realtime_priority: 30
        package: reathm_sim
        executable: force_profile
        role: control
