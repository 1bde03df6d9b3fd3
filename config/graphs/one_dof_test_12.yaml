# J-3 Test 12 through the real-time DDS graph: the 1-DOF rig (configuration 2, sweeping
# trajectory T_2 = 10 s .. 1 s) simulated by one_dof_sim, the sweeping target force
# f_c = 8 + 2 sin(2 pi t / T_c) (Table 2b) played by force_profile, actuator 1 under controller
# (21), its horizon adapting (eq. 20) for the first 60 s and then held (force_profile sets
# winch_controller.prediction.adaptive at run time). The same scenario file as
#   reathm-cosim config/scenarios/test_12_moving_variable_force.yaml --out test_12.json
# Run and report:  reathm-demo config/graphs/one_dof_test_12.yaml --out runs/one_dof_test_12
reathm_launch:
  ros__parameters:
    graph:
      name: one_dof_test_12
      parameter_files: [../rigs/one_dof_rig.yaml, ../scenarios/test_12_moving_variable_force.yaml,
                        ../experiments/one_dof_graph.yaml]
      nodes: [one_dof_sim, winch_controller, force_profile]
      until_exit: one_dof_sim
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
