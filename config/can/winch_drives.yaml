# CANopen bridge of one bus: four CiA 402 winch drives in cyclic synchronous position mode.
# Load together with the rig file (it gives rig.safe_pretension, rig.<winch>.spring_stiffness
# and rig.<winch>.spring_offset, used for safe pretension: theta_c = theta_w + f_safe /
# k_theta_r + theta_0, J-3 eq. (7); and rig.force_min / rig.force_max, which bound every
# target sent: k_theta_r (theta_c - theta_w - theta_0) in [f_min, f_max], J-3 eq. (5)).
# Keys: reathm_winch_driver/canopen_bridge/config.py.
# The EDS here is the winch drive's of reathm_winch_driver (installed to its share/, the one
# reathm_sim's emulated drives are built from); on the rig, point 'eds' at each vendor's EDS and the drum/force entries at the objects that carry
# the drum encoder and the load cell (on the drive or on another node, with its own EDS).
/**:
  ros__parameters:
    can:
      interface: socketcan          # 'virtual' for the in-process emulator
      channel: can0
      bitrate: 1000000
      sync_period: 0.005            # s, 200 Hz: SYNC + RPDO target position every cycle
      heartbeat_period: 0.1         # s, written to every node's 0x1017
      heartbeat_timeout: 0.35       # s, the bridge's heartbeat consumer
      master_node_id: 127           # node id of the bridge's own heartbeat
      master_heartbeat_period: 0.1  # s
      drive_heartbeat_timeout: 0.35 # s, written to the drives' 0x1016: they fault without us
      transition_timeout: 0.5       # s, per NMT / CiA 402 bring-up step
      feedback_timeout: 0.1         # s, older TPDO feedback is a fault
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
