"""rclpy nodes of reathm_sim: thin wrappers mapping messages onto the cores."""
