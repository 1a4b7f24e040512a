"""The real-arm port: a UR5 over RTDE (ur_rtde), exporting the same station ports as the
simulation. Hardware-only code; it imports nothing from ``drake_crack``'s simulation."""
