# The CANopen bus of the rig rehearsal (make demo-rig, config/graphs/barge_rig_rehearsal.yaml):
# the production canopen_bridge node on the four winch drives of config/can/winch_drives.yaml,
# which here are the rig emulator's (reathm_sim.rig_emulator: CiA 402 drives whose shafts are
# the simulated J-3 winch plants), reached over TCP on loopback through python-can's socketcand
# interface. Why socketcand and not slcan over socket://: reathm_sim/slcan_server.py (python-can
# reads an slcan socket byte by byte: 47 % of a core for this bus, measured).
# On the rig: config/can/winch_drives.yaml (socketcan, can0). Keys:
# reathm_winch_driver/canopen_bridge/config.py. Load after the rig file.
/**:
  ros__parameters:
    can:
      # The socketcand daemon of the rig emulator (reathm_sim.socketcand_server) on loopback,
      # through python-can's own socketcand interface; the emulator serves its drives there.
      interface: socketcand
      channel: can0                 # the bus name the daemon serves
      socketcand:
        host: 127.0.0.1
        port: 29536                 # socketcand's default port
      connect_timeout: 20.0         # s: the emulator may start after the bridge
      bitrate: 1000000
      sync_period: 0.005            # s, 200 Hz: SYNC + RPDO target position every cycle
      heartbeat_period: 0.1         # s, written to every node's 0x1017
      heartbeat_timeout: 0.35       # s, the bridge's heartbeat consumer
      master_node_id: 127           # node id of the bridge's own heartbeat
      master_heartbeat_period: 0.1  # s
      drive_heartbeat_timeout: 0.35 # s, written to the drives' 0x1016: they fault without us
      transition_timeout: 0.5       # s, per NMT / CiA 402 bring-up step
      # s, older TPDO feedback is a latched fault. 0.1 s on the rig (winch_drives.yaml); the
      # rehearsal runs the rig emulator, the bridge and the whole loop on one (2-core) computer,
      # where a stall of the emulator's process would look like dead drives.
      feedback_timeout: 0.25
      command_timeout: 0.1          # s, older commands -> safe pretension
      sdo_timeout: 0.3              # s
      safe_ramp_speed: 5.0          # rad/s, shaft slew rate towards safe pretension
      max_speed: 20.0               # rad/s, fastest shaft or drum: a target moves at most
                                    # max_speed x sync_period per cycle; feedback faster is a
                                    # fault (per winch: <winch>.max_speed)
      winches: [winch_1, winch_2, winch_3, winch_4]
      winch_1:
        node_id: 1
        eds: package://reathm_winch_driver/eds/winch_drive.eds
        position_scale: 5.992112452678286e-06   # rad/count: 2 pi / 2^20 (motor encoder)
        drum_angle: {index: 0x2100, subindex: 0, scale: 0.00038349519697141029, offset: 0.0}
        force: {index: 0x2110, subindex: 0, scale: 0.001, offset: 0.0}   # N/count
      winch_2:
        node_id: 2
        eds: package://reathm_winch_driver/eds/winch_drive.eds
        position_scale: 5.992112452678286e-06
        drum_angle: {index: 0x2100, subindex: 0, scale: 0.00038349519697141029, offset: 0.0}
        force: {index: 0x2110, subindex: 0, scale: 0.001, offset: 0.0}
      winch_3:
        node_id: 3
        eds: package://reathm_winch_driver/eds/winch_drive.eds
        position_scale: 5.992112452678286e-06
        drum_angle: {index: 0x2100, subindex: 0, scale: 0.00038349519697141029, offset: 0.0}
        force: {index: 0x2110, subindex: 0, scale: 0.001, offset: 0.0}
      winch_4:
        node_id: 4
        eds: package://reathm_winch_driver/eds/winch_drive.eds
        position_scale: 5.992112452678286e-06
        drum_angle: {index: 0x2100, subindex: 0, scale: 0.00038349519697141029, offset: 0.0}
        force: {index: 0x2110, subindex: 0, scale: 0.001, offset: 0.0}
