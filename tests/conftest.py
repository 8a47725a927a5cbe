"""System tests (tests/): the helpers in syslib.py are importable from every test module here."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
