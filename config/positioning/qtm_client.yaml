# The QTM real-time client of the positioning computer (thesis 2.2.2): reathm_positioning's
# qtm_client node, role `positioning`. It publishes platform/pose (frame basin) stamped with
# each frame's acquisition time. Lengths in m, angles in rad (QTM's mm are converted).
#   qtm_client --ros-args -r __ns:=/reathm --params-file config/positioning/qtm_client.yaml
# Against the emulated QTM of reathm_sim: python -m reathm_sim.qtm_emulator --port 22223
/**:
  ros__parameters:
    qtm:
      host: 127.0.0.1                # the computer running QTM (its RT server)
      port: 22223                    # QTM's little-endian RT port (base port 22222 + 1)
      body: platform                 # the rigid body's name in QTM's 6DOF bodies, exactly
      max_residual: 0.005            # m; a frame whose body residual is larger gives no pose
      # Where the platform frame {b} is in QTM's body frame {q}: O^b in {q} (m), and {b}'s
      # zyx Euler angles (roll, pitch, yaw; rad) relative to {q}.
      body_to_platform:
        translation: [0.0, 0.0, 0.0]
        rotation: [0.0, 0.0, 0.0]
      # Where QTM's global frame is in the basin frame {a}: identity when QTM's calibration
      # put its origin at O^a with z up along {a}'s axes.
      global_to_basin:
        translation: [0.0, 0.0, 0.0]
        rotation: [0.0, 0.0, 0.0]
      reconnect:
        initial_delay: 0.5           # s before the first retry, doubled after each failure
        max_delay: 5.0               # s, the longest wait between attempts
      connect_timeout: 3.0           # s for the connection and each command's reply
      stream_timeout: 1.0            # s without a frame: the connection is dropped, retried
      clock_offset_window: 10.0      # s of frames the clock offset (a minimum) is taken over
      # s, QTM's shortest delay from an exposure to its frame's receipt here (its real-time
      # processing and the network), which the offset estimate cannot tell from the clocks'
      # offset: subtracted from every stamp (reathm_positioning/config.py). The lab's value
      # from Qualisys' figures for its cameras, or measured; 0 stamps at the fastest receipt.
      latency: 0.0
