"""The layout's rules that an import can break: the renderer's truth (`annulus.synth.truth`)
is read by tests and benchmarks only, never by the analysis or its front ends."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "annulus"
TRUTH = "annulus.synth.truth"
NO_TRUTH = ("track", "fuse", "match", "diagnose", "pipeline", "cli")


def _imports(path: Path) -> set[str]:
    """Every module a file imports (``from a.b import c`` counts as a.b and a.b.c)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
            found |= {f"{node.module}.{a.name}" for a in node.names}
    return found


def test_the_scan_sees_an_import_of_the_truth():
    assert TRUTH in _imports(ROOT / "tests" / "test_track_clip.py")
    assert TRUTH in _imports(ROOT / "tests" / "test_match_rendered.py")


@pytest.mark.parametrize("package", NO_TRUTH)
def test_the_analysis_never_imports_the_truth(package):
    files = sorted((PKG / package).rglob("*.py"))
    assert files, package
    readers = [str(f.relative_to(ROOT)) for f in files if TRUTH in _imports(f)]
    assert readers == [], readers
