# J-2 section 4: actuator placement for ReaTHM testing of a moored barge (Procedure 1).
# Run:  reathm-placement config/placement/j2_barge.yaml --out runs/placement/j2_barge.json --workers 2
# Keys: src/reathm_allocation/reathm_allocation/placement/spec.py (module docstring).
/**:
  ros__parameters:
    placement_problem:
      name: j2_barge
      # 4.1.1: eta_3 = (x, y, yaw), w = (w_x, w_y, w_yaw), m = 3, n = 4.
      controlled_dofs: [x, "y", yaw]     # quoted: a plain y is a boolean to rcl
      cables: [cable_1, cable_2, cable_3, cable_4]
      # Table 2 (a): body-fixed lever arms r_i^b, m.
      cable_1: {anchor: [0.175, 0.95, 0.0]}
      cable_2: {anchor: [0.175, -0.95, 0.0]}
      cable_3: {anchor: [-0.175, -0.95, 0.0]}
      cable_4: {anchor: [-0.175, 0.95, 0.0]}
      # 4.1.4: cost function (5) and tension bounds.
      cost:
        force_min: 1.0             # N
        force_max: 50.0            # N
        preferred_force: 10.0      # N, f_0
        alpha: 20.0                # N
        c1: 0.1
        c2: 0.1
      # Eq. (14): x^2 + 2 y^2 < 3 and |yaw| <= 20 - 10 (x^2 + 2 y^2) / 3 degrees.
      workspace:
        centre: [0.0, 0.0]
        quadratic: [1.0, 2.0]
        bound: 3.0
        yaw_lower_deg: [-20.0, 10.0]
        yaw_upper_deg: [20.0, -10.0]
        grid:
          spacing: 0.2             # m, (x, y) cells
          yaw_spacing_deg: 4.0     # yaw cells
          boundary_points: 48      # perimeter poses added to the feasibility / collision check
      # Eq. (15): [-12 - 2x, -8 - y, -2 - yaw] <= w <= [12 - 2x, 8 - y, 2 - yaw] (N, N, N m).
      wrench_requirement:
        lower: [-12.0, -8.0, -2.0]
        upper: [12.0, 8.0, 2.0]
        pose_gain: [-2.0, 0.0, 0.0,
                    0.0, -1.0, 0.0,
                    0.0, 0.0, -1.0]
      # Eqs. (9)-(13), 4.1.2. The basin is 16.2 m x 6.7 m: walls at x = 8.1 and y = +-3.35.
      # The actuators stand 10 cm off the walls, so the exit lines are Lambda_1..3 of eq. (11)
      # (y = 3.25 for 0 <= x <= 8; x = 8; y = -3.25) and l_pa runs 0 .. 22.5 m as in eq. (13).
      placement:
        walls: [lambda_1, lambda_2, lambda_3]
        lambda_1: {start: [0.0, 3.35], end: [8.1, 3.35]}
        lambda_2: {start: [8.1, 3.35], end: [8.1, -3.35]}
        lambda_3: {start: [8.1, -3.35], end: [0.0, -3.35]}
        protrusion: 0.1
        exit_height: 0.0
        # Eq. (9): p_a1 = (x, y, -z_c), p_a2 = (x, -y, z_c), p_a3 = (-x, -y, -z_c), p_a4 = (-x, y, z_c).
        mirror_x: [1.0, 1.0, -1.0, -1.0]
        mirror_y: [1.0, -1.0, -1.0, 1.0]
        # Eq. (12): crossed (y_act <= 0, cable 1 crosses cable 2): raised / lowered 2.5 cm.
        crossing:
          axis: "y"
          z_offset: 0.025
          z_sign: [-1.0, 1.0, -1.0, 1.0]
      # Algorithm 1. The barge is 2.0 m x 0.45 m with the fairlead anchors 5 cm inside its
      # edges; the collision outline is the convex polygon through the four anchors (a cable
      # leaving its anchor outwards clears the deck edge, one heading across the deck collides).
      collision:
        critical_distance: 0.005   # m, delta_lim (thin braided lines)
        hull_x: [0.175, -0.175, -0.175, 0.175]
        hull_y: [0.95, 0.95, -0.95, -0.95]
        hull_z: 0.0
      # Eq. (17): kappa_g = 10, kappa_1 = 5 [kx ky 0.5], kappa_2 = [kx ky 0.1],
      # kappa_3 = 0.2 [kx ky 0.1], with (kx, ky) = (1, 1), (4, 1), (1, 4) (section 4.2).
      prioritisations: [prioritisation_1, prioritisation_2, prioritisation_3]
      prioritisation_1:
        kappa_g: 10.0
        kappa_1: [5.0, 5.0, 2.5]
        kappa_2: [1.0, 1.0, 0.1]
        kappa_3: [0.2, 0.2, 0.02]
      prioritisation_2:
        kappa_g: 10.0
        kappa_1: [20.0, 5.0, 2.5]
        kappa_2: [4.0, 1.0, 0.1]
        kappa_3: [0.8, 0.2, 0.02]
      prioritisation_3:
        kappa_g: 10.0
        kappa_1: [5.0, 20.0, 2.5]
        kappa_2: [1.0, 4.0, 0.1]
        kappa_3: [0.2, 0.8, 0.02]
      search:
        parameter_step: 0.1        # m along the walls (coarse grid over 0 .. 22.5)
        refine_step: 0.02          # m, fine grid around each class optimum
        refine_window: 1           # coarse steps either side
        allocation_tolerance: 1.0e-6
      # Table 2 (d), (e): the actuator configurations of Example 1 and Figs. 9-12.
      references: [actuator_configuration_1, actuator_configuration_2]
      actuator_configuration_1:    # uncrossed
        exit_x: [3.25, 3.25, -3.25, -3.25]
        exit_y: [3.25, -3.25, -3.25, 3.25]
        exit_z: [0.0, 0.0, 0.0, 0.0]
      actuator_configuration_2:    # crossed
        exit_x: [3.25, 3.25, -3.25, -3.25]
        exit_y: [-3.25, 3.25, 3.25, -3.25]
        exit_z: [-0.025, 0.025, -0.025, 0.025]
      # Table 2 (c): the platform configurations of Example 1.
      reference_poses: [platform_configuration_1, platform_configuration_2]
      platform_configuration_1:
        configuration: actuator_configuration_1
        pose: [0.0, 0.0, 0.0]
      platform_configuration_2:
        configuration: actuator_configuration_1
        pose: [1.9, -0.7, -0.15]
      plots:
        enabled: true
        map_spacing: 0.2           # m, Fig. 11 map cells
        map_yaw_step_deg: 2.0
        map_yaw_max_deg: 30.0
