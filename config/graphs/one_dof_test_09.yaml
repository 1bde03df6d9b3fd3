# J-3 Test 9 through the real-time DDS graph: the 1-DOF rig (configuration 2, fast trajectory
# T_2 = 4 s) simulated by one_dof_sim, f_c = 8 N played by force_profile, actuator 1 under the
# winch_controller process, whose controller force_profile switches (7) -> (17) -> (21) at run
# time through its parameter winch_controller.controller. The same scenario file as
#   reathm-cosim config/scenarios/test_09_controller_comparison.yaml --out test_09.json
# Run and report:  reathm-demo config/graphs/one_dof_test_09.yaml --out runs/one_dof_test_09
reathm_launch:
  ros__parameters:
    graph:
      name: one_dof_test_09
      # Rig first, then the scenario (which overrides it), as reathm-cosim loads them.
      parameter_files: [../rigs/one_dof_rig.yaml, ../scenarios/test_09_controller_comparison.yaml,
                        ../experiments/one_dof_graph.yaml]
      nodes: [one_dof_sim, winch_controller, force_profile]
      until_exit: one_dof_sim     # the simulator ends the run after the scenario's duration
      recorder_realtime_priority: 20  # its DDS threads only: see barge_surge_decay.yaml
      one_dof_sim:
        realtime_priority: 40
        package: reathm_sim
        executable: one_dof_sim
        role: simulator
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
