# Rehearsal of the real rig (issue 12): the moored-barge surge decay of barge_surge_decay.yaml
# with the production nodes exactly as on the rig: qtm_client (Qualisys QTM RT, role
# positioning), numerical_substructure, load_reference, force_allocation, the winch controllers
# and canopen_bridge (CiA 402 drives over CANopen). The simulator stands only behind emulated
# devices: rig_emulator (role simulator) holds the physics (barge, winch plants, ideal twin)
# behind an emulated QTM RT server (qtm.host:qtm.port, 200 Hz) and emulated drives on a
# socketcand CAN bus (can.socketcand.host:port); it publishes only /reathm/sim/*.
# On the rig: drop rig_emulator, point qtm.host at the QTM computer and use
# config/can/winch_drives.yaml (SocketCAN) instead of ../can/barge_rig_rehearsal.yaml.
reathm_launch:
  ros__parameters:
    graph:
      name: barge_rig_rehearsal
      namespace: /reathm
      parameter_files: [../rigs/barge_configuration_2.yaml, ../experiments/barge_surge_decay.yaml,
                        ../positioning/qtm_client.yaml, ../can/barge_rig_rehearsal.yaml,
                        ../experiments/barge_rig_rehearsal.yaml]
      nodes: [rig_emulator, qtm_client, numerical_substructure, load_reference,
              force_allocation, winch_controller, canopen_bridge]
      until_exit: rig_emulator      # the emulator ends the experiment, as basin_sim does
      recorder_realtime_priority: 20  # its DDS threads only: see barge_surge_decay.yaml
      # The control computer's loop nodes in one process, handing w_ref and f_c to each other
      # directly (see barge_surge_decay.yaml); the CAN bridge keeps a process of its own, so
      # that its SYNC cycle never waits for their Python.
      intra_process: true
      rig_emulator:
        realtime_priority: 40
        package: reathm_sim
        executable: rig_emulator
        role: simulator
      qtm_client:
        realtime_priority: 38
        package: reathm_positioning
        executable: qtm_client
        role: positioning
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
        for_each_cable: true
      canopen_bridge:
        realtime_priority: 39
        package: reathm_winch_driver
        executable: canopen_bridge
        role: control
