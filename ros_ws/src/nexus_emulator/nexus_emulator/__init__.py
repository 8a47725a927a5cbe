"""Nexus 10011 board emulator: the firmware's behaviour on a pseudo-terminal (see cli.py)."""
