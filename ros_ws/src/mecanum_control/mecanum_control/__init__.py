"""Trajectory following for the Mecanum vehicle: built-in trajectories, feasibility, controllers."""
