"""The dependency rule (DESIGN A): imports point one way between the folders. Checked on the AST.

Every module belongs to one layer; a layer may import only the layers listed for it. Lazy imports
inside functions and ``TYPE_CHECKING`` imports count like any other: they are dependencies too.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("agc_rt", "drivers", "sim_backend")

#: layer -> the module prefixes it is made of (longest prefix wins)
LAYERS: dict[str, tuple[str, ...]] = {
    # the words every part shares: records, errors, the Protocols, the cylinder's parameters and
    # the plugin tables (strings only, so nothing here imports a device stack)
    # and what every console script and writer shares: exit codes, --version, the journal format
    "vocabulary": ("agc_rt", "agc_rt.types", "agc_rt.errors", "agc_rt.interfaces", "agc_rt.model",
                   "agc_rt.mill_disturbance",
                   "agc_rt.registry", "agc_rt.console", "agc_rt.journal"),
    "config": ("agc_rt.config",),  # strict builder, YAML files, section records, AppConfig
    "control": ("agc_rt.control",),  # the control laws
    "cycle": ("agc_rt.cycle",),  # one cycle: loop, supervisor, limits, pacers, references, metrics
    "datalog": ("agc_rt.datalog",),  # the log: schema, sinks, writer, reader, agc-log tools
    "composition": ("agc_rt.bringup",),  # the one place a config becomes objects
    "daemon": ("agc_rt.daemon",),  # agc-run as a service: signals, rt setup, socket, operator
    "entry": ("agc_rt.cli", "agc_rt.ctl", "agc_rt.replay"),  # command lines and log replay
    "identify": ("agc_rt.identify",),  # commissioning: experiments through the daemon, the fit
    "drivers": ("drivers",),
    "sim_backend": ("sim_backend",),
}

#: layer -> the layers it may import (itself always included)
ALLOWED: dict[str, set[str]] = {
    "vocabulary": set(),
    "config": {"vocabulary"},
    "control": {"vocabulary"},
    "cycle": {"vocabulary", "config"},
    "datalog": {"vocabulary", "config"},
    "composition": {"vocabulary", "config", "cycle", "datalog"},
    "daemon": {"vocabulary", "config", "cycle", "datalog", "composition"},
    "entry": {"vocabulary", "config", "cycle", "datalog", "composition", "daemon"},
    "identify": {"vocabulary", "config", "cycle", "datalog", "composition", "daemon"},
    # plugins: they parse their own config section with agc_rt.config's builder
    "drivers": {"vocabulary", "config"},
    "sim_backend": {"vocabulary", "config"},
}

#: single modules allowed one more import than their layer, each with its reason
EXCEPTIONS: dict[str, set[str]] = {
    "sim_backend.plant": {"agc_rt.control.lugre"},  # the plant's friction is the same LuGre model
    # agc-sim shares the driver's node-role map and its bus opening (udp_multicast: NoEcho)
    # and takes the same real-time setup as agc-run's loop (SCHED_FIFO, mlockall)
    "sim_backend.cli": {"drivers.cia402.plugin", "drivers.canbus", "agc_rt.daemon.rt"},
    # the mill's in-process transport: python-can's virtual channel without deep copies
    "sim_backend.mill": {"drivers.canbus"},
}

#: the control laws are pure: no clock, no I/O, no randomness (bit-exact replay depends on it)
LAW_FORBIDDEN = ("time", "datetime", "os", "io", "sys", "socket", "select", "selectors", "signal",
                 "threading", "multiprocessing", "asyncio", "subprocess", "pathlib", "shutil",
                 "tempfile", "logging", "random", "can", "canopen", "mcap", "yaml")

#: import circles that exist today and are to be removed (issue 13 item 5); no new ones
KNOWN_CIRCLES: set[frozenset[str]] = set()


@cache
def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            out[".".join(p for p in rel.parts if p != "__init__")] = path
    return out


def _project_module(name: str) -> str | None:
    """The project module an imported name lives in (``agc_rt.cycle.loop`` for
    ``agc_rt.cycle.loop.ControlLoop``), or None outside the project."""
    while name and name not in modules():
        name = name.rpartition(".")[0]
    return name or None


def raw_imports(path: Path) -> list[str]:
    """Every absolute module name an import statement in ``path`` names (for ``from a import b``
    both ``a.b`` and ``a``, so a submodule imported by name counts as itself)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found += [f"{node.module}.{a.name}" for a in node.names]
    return found


@cache
def imports(name: str) -> frozenset[str]:
    """The project modules ``name`` imports."""
    hits = {_project_module(m) for m in raw_imports(modules()[name])}
    return frozenset(m for m in hits if m and m != name)


def layer_of(name: str) -> str:
    """The layer of a module: its longest matching prefix (the bare package ``agc_rt`` matches only
    its own ``__init__``, so a new top-level module must be declared)."""
    best, layer = "", ""
    for candidate, prefixes in LAYERS.items():
        for prefix in prefixes:
            hit = name == prefix or (prefix != "agc_rt" and name.startswith(prefix + "."))
            if hit and len(prefix) > len(best):
                best, layer = prefix, candidate
    return layer


def violations(name: str, targets: frozenset[str] | set[str]) -> list[str]:
    """What ``name`` may not import among ``targets``, as readable lines."""
    own = layer_of(name)
    allowed = ALLOWED[own] | {own}
    return [f"{name} ({own}) imports {t} ({layer_of(t)}); {own} may import {sorted(allowed)}"
            for t in sorted(targets)
            if layer_of(t) not in allowed and t not in EXCEPTIONS.get(name, set())]


@pytest.mark.parametrize("name", sorted(modules()))
def test_every_module_belongs_to_a_declared_layer(name: str) -> None:
    assert layer_of(name), (f"{name} is in no layer: add its folder to LAYERS (and its allowed "
                            f"imports to ALLOWED) in tests/unit/test_layering.py")


@pytest.mark.parametrize("name", sorted(modules()))
def test_imports_follow_the_dependency_rule(name: str) -> None:
    assert violations(name, imports(name)) == []


@pytest.mark.parametrize("name", sorted(m for m in modules() if layer_of(m) == "control"))
def test_control_laws_import_no_clock_or_io(name: str) -> None:
    bad = sorted(m for m in raw_imports(modules()[name])
                 if m.split(".")[0] in LAW_FORBIDDEN)
    assert bad == [], f"{name} imports {bad}: a law takes time as an argument and does no I/O"


def test_config_sections_do_not_import_yaml() -> None:
    roots = {m.split(".")[0] for m in raw_imports(modules()["agc_rt.config.sections"])}
    assert "yaml" not in roots


def test_the_cycle_loads_no_yaml_parser() -> None:
    """The loop, supervisor, limits, metrics and rt setup need the section records only."""
    code = ("import sys, agc_rt.cycle.loop, agc_rt.cycle.metrics, agc_rt.daemon.rt; "
            "print(sorted(m for m in sys.modules if m == 'yaml' or m.startswith('agc_rt.config')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=60, check=True).stdout
    assert out.strip() == "['agc_rt.config', 'agc_rt.config.builder', 'agc_rt.config.sections']"


def _reaches(start: str, goal: str) -> bool:
    seen, todo = set(), [start]
    while todo:
        m = todo.pop()
        if m == goal:
            return True
        if m not in seen:
            seen.add(m)
            todo.extend(imports(m))
    return False


def test_no_new_import_circles() -> None:
    circles = {frozenset({a, b}) for a in modules() for b in imports(a)
               if a < b and _reaches(b, a)}
    new = sorted(sorted(c) for c in circles - KNOWN_CIRCLES)
    assert not new, f"new import circles: {new}"


@pytest.mark.parametrize(("name", "target"), [
    ("agc_rt.control.pid", "agc_rt.cycle.loop"),  # a law reaching into the cycle
    ("agc_rt.cycle.loop", "agc_rt.daemon.service"),  # the cycle importing the daemon
    ("agc_rt.config.sections", "agc_rt.cycle.safety"),  # config reaching up
    ("drivers.layout", "agc_rt.cycle.loop"),  # a driver importing the runtime
    ("sim_backend.mill", "drivers.layout"),  # the simulator importing the real driver
    ("agc_rt.bringup", "drivers.cia402.plugin"),  # the runtime importing a device stack
    ("agc_rt.types", "agc_rt.config"),  # the vocabulary importing anything above it
])
def test_the_rule_rejects_a_violation(name: str, target: str) -> None:
    assert name in modules() and target in modules()
    assert violations(name, {target}), f"{name} -> {target} should be refused"
