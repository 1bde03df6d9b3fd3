# Graph layout of the moored-barge surge decay test: which node runs on which computer role.
# Read by reathm-launch (ROS 2 parameter YAML, like every config file of the project).
# On the lab, run `reathm-launch THIS_FILE --role control` on the control-cycle computer,
# `--role numerical` on the numerical-simulator computer, ...; `--all` runs them all here.
reathm_launch:
  ros__parameters:
    graph:
      name: barge_surge_decay
      # Namespace of every node and topic (default /reathm): another rig or experiment on the
      # same ROS domain takes its own, e.g. /basin_b.
      namespace: /reathm
      # Parameter files every node gets, in order (paths relative to this file).
      parameter_files: [../rigs/barge_configuration_2.yaml, ../experiments/barge_surge_decay.yaml]
      nodes: [basin_sim, numerical_substructure, load_reference, force_allocation, winch_controller]
      # The run ends when this node exits (the simulator ends the experiment).
      until_exit: basin_sim
      # Real-time scheduling (SCHED_FIFO priority, 0 = normal): the loop must not wait for
      # whatever else the computer runs. The simulator, standing for physics, goes first.
      # The recorder's priority goes to its DDS reception threads only, below every loop node:
      # they move arriving messages into the recorder's readers (5 s deep) so that nothing
      # is lost while the loop keeps the CPU; its Python bag writer stays at normal priority
      # (a recorder wholly at a real-time priority held the simulator's samples up for
      # 100-400 ms every few tens of seconds, measured with a gap monitor over 60 s runs).
      recorder_realtime_priority: 20
      # The control computer's nodes share one process (reathm-container): on the 2-core test
      # machine six processes of one message in and one out at 200 Hz cost more in per-process
      # overhead than in their own work (bench/loop.py prints each process's CPU). With
      # intra_process they hand w_ref and f_c to each other directly, as rclcpp's
      # use_intra_process_comms does, and still publish them on DDS for the recorder and every
      # other reader (reathm_common.intra_process): bench/loop.py measured 2.23 -> 1.92 ms
      # processing and 46.9 -> 39.7 % CPU against two processes without it.
      intra_process: true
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
      winch_controller:
        realtime_priority: 35
        package: reathm_winch_driver
        executable: winch_controller
        role: control
        process: control
        # One node per winch of the rig, named winch_controller_<cable>, -p winch_name:=<cable>.
        for_each_cable: true
