# make demo-can: the force profile ends the run (no simulator in this graph).
/**:
  ros__parameters:
    force_profile:
      exit_after_profile: true
