"""Fixtures for the hardware-path tests: the board emulator (nexus_emulator) on a real pty."""

from __future__ import annotations

import pytest

from nexus_driver.emulator_harness import EmulatorFactory


@pytest.fixture
def emulator(processes, tmp_path):
    """Factory: ``emulator(*cli_args)`` starts a board emulator and returns its handle."""
    return EmulatorFactory(processes, tmp_path)
