"""Wheelchair-propulsion analysis of the thesis's chapter 5 on motion-capture recordings."""
