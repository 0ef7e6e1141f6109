"""Imports run one way: service -> workers -> tracer; tracer.kernels is private to tracer."""
import ast
from pathlib import Path

ROOT = Path(__file__).parent.parent
FORBIDDEN = {"tracer": {"workers", "service"}, "workers": {"service"}}


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


def test_imports_run_one_way():
    for package, banned in FORBIDDEN.items():
        for path in (ROOT / package).rglob("*.py"):
            for name in _imports(path):
                assert name.split(".")[0] not in banned, f"{path} imports {name}"


def test_kernels_are_private_to_tracer():
    for package in ("workers", "service"):
        for path in (ROOT / package).rglob("*.py"):
            for name in _imports(path):
                assert not name.startswith("tracer.kernels"), f"{path} imports {name}"
