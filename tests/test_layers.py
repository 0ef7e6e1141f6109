"""Imports run one way: service -> workers -> tracer; tracer.kernels is private to tracer."""
import ast

import pytest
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


#: Inside service, each concern is a package; imports run api -> course, auth -> jobs (and all
#: may use service.config and service.errors, which import no other part of service).
SERVICE_FORBIDDEN = {
    "jobs": {"api", "course", "auth", "cli"},
    "course": {"api", "auth", "cli"},
    "auth": {"api", "course", "cli"},
    "api": {"cli"},
}
SERVICE_FOUNDATION = {"config", "errors"}


def _service_part(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "service" and len(parts) > 1 else None


def test_service_packages_import_one_way():
    service = ROOT / "service"
    for package, banned in SERVICE_FORBIDDEN.items():
        for path in (service / package).rglob("*.py"):
            for name in _imports(path):
                part = _service_part(name)
                assert part not in banned, f"{path} imports {name}"
    for module in SERVICE_FOUNDATION:
        for name in _imports(service / f"{module}.py"):
            part = _service_part(name)
            assert part is None or part in SERVICE_FOUNDATION, f"service/{module}.py imports {name}"


def test_service_code_lives_in_its_packages():
    """Top-level service modules are only the CLI and the shared foundation."""
    top = {p.stem for p in (ROOT / "service").glob("*.py")}
    assert top == {"__init__", "cli"} | SERVICE_FOUNDATION
    for package in SERVICE_FORBIDDEN:
        doc = ast.get_docstring(ast.parse((ROOT / "service" / package / "__init__.py").read_text()))
        assert doc and "May import" in doc, f"service/{package} says what it may import"


def test_every_package_is_installed():
    """pyproject's package list names every folder with an __init__.py (a package left out is
    missing from a non-editable install, such as the Gradescope autograder's)."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for top in ("tracer", "workers", "service")
             for p in (ROOT / top).rglob("__init__.py")}
    assert listed == found
