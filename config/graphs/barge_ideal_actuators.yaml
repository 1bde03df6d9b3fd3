# Graph layout of the moored-barge decay test on ideal actuators (sim.actuators: ideal): the
# cables pull with f_c from its arrival, so no winch controllers run. The force delay alone,
# the case of C-2 eq. (12), for the delay-sweep study (config/studies/delay_sweep.yaml).
# Read by reathm-launch; the roles, priorities and processes are those of
# config/graphs/barge_surge_decay.yaml (whose comments say why).
reathm_launch:
  ros__parameters:
    graph:
      name: barge_ideal_actuators
      namespace: /reathm
      # Parameter files every node gets, in order (paths relative to this file).
      parameter_files: [../rigs/barge_configuration_2.yaml, ../experiments/barge_surge_decay.yaml,
                        ../experiments/ideal_actuators.yaml]
      nodes: [basin_sim, numerical_substructure, load_reference, force_allocation]
      until_exit: basin_sim
      recorder_realtime_priority: 20
      intra_process: true   # w_ref to the allocation directly (see barge_surge_decay.yaml)
      basin_sim:
        realtime_priority: 40
        package: reathm_sim
        executable: basin_sim
        role: simulator
      numerical_substructure:
        realtime_priority: 30
        package: reathm_numerical
        executable: numerical_substructure
        role: numerical
      load_reference:
        realtime_priority: 30
        package: reathm_numerical
        executable: load_reference
        role: control
        process: control
      force_allocation:
        realtime_priority: 30
        package: reathm_allocation
        executable: force_allocation
        role: control
        process: control
