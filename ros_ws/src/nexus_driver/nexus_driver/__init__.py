"""Nexus 10011 board: serial protocol, emulator and driver node."""
