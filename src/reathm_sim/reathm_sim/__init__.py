"""Simulator of everything physical in a ReaTHM test: moored platform, cables, J-3 winch plants,
load cells, motion capture, and the ideal unpartitioned twin."""
