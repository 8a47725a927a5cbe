"""Dynamics of the thesis's Mecanum vehicle and wheelchair (pure numpy/scipy core; ROS glue in node.py)."""
