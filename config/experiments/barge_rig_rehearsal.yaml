# The rig rehearsal's devices (config/graphs/barge_rig_rehearsal.yaml, make demo-rig), loaded
# after barge_surge_decay.yaml: what the production nodes must know of the lab's motion
# capture and CAN bus that the simulator graph does not have. On the rig, the lab's own
# figures take the place of these.
/**:
  ros__parameters:
    # QTM's exposure -> frame delay, which the QTM client's clock-offset estimate cannot see:
    # the rig emulator's QTM sends each frame sim.mocap.delay = 10 ms after its exposure (the
    # simulator graph's motion-capture delay, barge_surge_decay.yaml), so its stamps are the
    # exposures again.
    qtm:
      latency: 0.010                  # s, = sim.mocap.delay
    # On a CANopen bus theta_c waits in the bridge for the next SYNC (0-5 ms, half a 5 ms
    # period on average) before the drive latches it; its servo delay tau_cs counts from the
    # latch. Both delay predictions add that wait to what they have over basin_sim (whose
    # drives act on a command at once):
    load_reference:
      horizon_from_stamps:
        actuator_delay: 0.0175        # s, tau_cs 15 ms + the SYNC wait 2.5 ms
    winch_controller:
      prediction:
        horizon: 0.0205               # s, barge_surge_decay.yaml's 18.0 ms + the SYNC wait
