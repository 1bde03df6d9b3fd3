"""Cable kinematics and force allocation for overconstrained cable-driven parallel robots."""
