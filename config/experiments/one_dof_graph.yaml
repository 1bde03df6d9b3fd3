# How the real-time DDS graph plays a J-3 scenario on the 1-DOF rig (config/graphs/one_dof_*.yaml):
# the scenario file (config/scenarios/*.yaml, the one reathm-cosim runs) gives the target force,
# the trajectory of actuator 2 and the controller phases; this file says which processes do what.
/**:
  ros__parameters:
    # The graph's single winch_controller process: actuator 1 (cosim.winch) under force control.
    winch_name: winch_1
    experiment:
      run: main                   # the run of the scenario file to play (cosim.runs)
      settle_time: 1.0            # s of normal commands before one_dof_sim starts the trajectory
      start_timeout: 60.0         # s to close the loop, else one_dof_sim fails the run
      command_timeout: 0.1        # s, a command older than this does not count as closed
    force_profile:
      cables: [winch_1]           # the cables whose f_c it plays (cosim.target_force)
      controller_nodes: [winch_controller]   # whose parameters it switches per phase
      exit_after_profile: false   # one_dof_sim ends the run
