"""Motion decision: kinematics, odometry, PID, behaviours (plug-ins) and the arbiter."""
