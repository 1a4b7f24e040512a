"""Motion: UR5 inverse kinematics, jerk-limited trajectories, the guarded press and the touch sequence."""
