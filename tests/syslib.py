"""Helpers of the system tests: the workspace's packages and entry points, bags, trajectories."""

from __future__ import annotations

import ast
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
SRC = REPO_ROOT / 'ros_ws' / 'src'
FIXTURES = Path(__file__).resolve().parent / 'fixtures'


@dataclass(frozen=True)
class Package:
    name: str
    path: Path

    @property
    def manifest(self) -> ET.Element:
        return ET.parse(self.path / 'package.xml').getroot()

    def dependencies(self, *kinds: str) -> set[str]:
        kinds = kinds or ('depend', 'exec_depend', 'build_depend', 'build_export_depend', 'test_depend')
        return {e.text.strip() for k in kinds for e in self.manifest.findall(k) if e.text}

    def console_scripts(self) -> list[str]:
        """Executable names of setup.py's console_scripts (read from its AST, never executed)."""
        tree = ast.parse((self.path / 'setup.py').read_text())
        names: list[str] = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Dict):
                for key, value in zip(node.keys, node.values, strict=True):
                    if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                        names += [ast.literal_eval(e).split('=')[0].strip() for e in value.elts]
        return names


def packages() -> list[Package]:
    return sorted((Package(p.parent.name, p.parent) for p in SRC.glob('*/package.xml')),
                  key=lambda p: p.name)

