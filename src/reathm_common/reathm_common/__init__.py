"""Shared, ROS-free helpers of the ReaTHM-CDPR packages: typed parameter access and
parameter-file loading (``params``), the rig description (``rig``)."""
