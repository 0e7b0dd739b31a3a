"""The dependency rule (DESIGN A): imports point one way. Checked on the source's AST."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

ALLOWED = {
    # package prefix -> allowed import prefixes (besides the stdlib and third-party packages)
    "agc_rt.control": ("agc_rt.types", "agc_rt.model", "agc_rt.errors", "agc_rt.interfaces",
                       "agc_rt.control"),
    "drivers": ("agc_rt.types", "agc_rt.interfaces", "agc_rt.errors", "agc_rt.model",
                "agc_rt.config", "drivers"),
    "sim_backend": ("agc_rt.types", "agc_rt.interfaces", "agc_rt.errors", "agc_rt.model",
                    "agc_rt.config", "agc_rt.control.lugre", "agc_rt.cli", "agc_rt.console",
                    "sim_backend",
                    "drivers"),
    "agc_rt": ("agc_rt",),
}
PROJECT = ("agc_rt", "drivers", "sim_backend", "tools")


def modules() -> list[tuple[str, Path]]:
    out = []
    for pkg in ("agc_rt", "drivers", "sim_backend"):
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            name = ".".join(p for p in rel.parts if p != "__init__")
            out.append((name, path))
    return out


def imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append(node.module)
    return [m for m in found if m.split(".")[0] in PROJECT]


@pytest.mark.parametrize(("name", "path"), modules(), ids=lambda v: str(v))
def test_imports_follow_the_dependency_rule(name: str, path: Path) -> None:
    rule = next(prefix for prefix in ALLOWED if name == prefix or name.startswith(prefix + "."))
    allowed = ALLOWED[rule]
    for mod in imports(path):
        ok = any(mod == a or mod.startswith(a + ".") for a in allowed)
        assert ok, f"{name} imports {mod}; allowed: {allowed}"
