"""Nexus 10011 board: serial protocol, link core, wiring check and driver node (no simulator)."""
