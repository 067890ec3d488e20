"""Simulated parallel SCARA robot: kinematics, Pinocchio closed-chain dynamics, plant node."""
