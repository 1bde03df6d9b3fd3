"""Launcher per computer role, rosbag2 recorder, and the bag analysis and report of a ReaTHM
run."""
