"""rclpy nodes of reathm_allocation: thin wrappers mapping messages onto the cores."""
