"""The firmware builds for the ATmega328P within its budget, and the C codec passes the shared
test vectors when compiled on the host with gcc (C) and g++ (C++). Runs make in a temporary build
directory. Set NEXUS_SKIP_FIRMWARE=1 to skip on a machine without gcc-avr/avr-libc."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / 'firmware'
FLASH_LIMIT = 28 * 1024
RAM_LIMIT = 1536


def _make(build: Path, *targets: str, **variables: str) -> subprocess.CompletedProcess:
    if shutil.which('make') is None:
        pytest.fail('make is missing (system-packages.txt)')
    args = ['make', '-C', str(FIRMWARE), f'BUILD={build}', *targets]
    args += [f'{k}={v}' for k, v in variables.items()]
    return subprocess.run(args, capture_output=True, text=True, timeout=300, check=False)


def _need_avr() -> None:
    if shutil.which('avr-gcc') is None:
        if os.environ.get('NEXUS_SKIP_FIRMWARE') == '1':
            pytest.skip('avr-gcc missing and NEXUS_SKIP_FIRMWARE=1')
        pytest.fail('avr-gcc is missing: apt-get install gcc-avr avr-libc (./dev setup does it)')


def test_c_codec_host_test_gcc_and_gxx(tmp_path: Path) -> None:
    result = _make(tmp_path, 'host-test')
    assert result.returncode == 0, result.stdout + result.stderr
    assert re.search(r'host_test \(C\): \d+ vectors, 0 failures', result.stdout), result.stdout
    assert re.search(r'host_test \(C\+\+\): \d+ vectors, 0 failures', result.stdout), result.stdout


def test_firmware_builds_within_flash_and_ram_budget(tmp_path: Path, summary_line) -> None:
    _need_avr()
    result = _make(tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    match = re.search(r'firmware size: flash (\d+) bytes .*static RAM (\d+) bytes', result.stdout)
    assert match, result.stdout
    flash, ram = int(match[1]), int(match[2])
    summary_line(f'firmware (ATmega328P): flash {flash} B of {FLASH_LIMIT}, '
                 f'static RAM {ram} B of {RAM_LIMIT}')
    assert 1000 < flash <= FLASH_LIMIT
    assert 100 < ram <= RAM_LIMIT
    assert (tmp_path / 'nexus_firmware.hex').read_text().startswith(':')
    # the budget check itself bites
    over = _make(tmp_path, 'size', RAM_LIMIT=str(ram - 1))
    assert over.returncode != 0 and 'OVER BUDGET' in over.stdout
