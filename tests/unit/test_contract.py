"""The hardware contract is declared (agc_rt.interfaces), never probed by attribute name."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from agc_rt.cycle.timing import PeriodicPacer, SteppedPacer
from agc_rt.datalog.memory_sink import MemorySink
from agc_rt.interfaces import EventSource, FaultResettable, FrameSink, LinkReporter, SyncSource
from drivers.cia402.hardware import Cia402Hardware
from sim_backend.inprocess import SimHardware

ROOT = Path(__file__).resolve().parents[2]

#: reflection on a literal name that is not a capability probe: (file, attribute) and why
NOT_CAPABILITIES = {
    ("agc_rt/daemon/rt.py", "strerror"),  # an OSError subclass may lack it: fall back to str()
    ("agc_rt/datalog/mcap_sink.py", "memfd_create"),  # a platform function (Linux >= 3.17)
    ("agc_rt/datalog/mcap_sink.py", "cycles"),  # the writer's own rings, when its start failed
    ("agc_rt/datalog/mcap_sink.py", "frames"),
    ("agc_rt/control/arc.py", "__slots__"),  # the Command record's layout, for a fast constructor
}


def literal_probes(root: Path = ROOT) -> list[tuple[str, str, int]]:
    """(file, attribute, line) of every hasattr/getattr/setattr naming a literal attribute."""
    out = []
    for pkg in ("agc_rt", "drivers", "sim_backend"):
        for path in sorted((root / pkg).rglob("*.py")):
            rel = str(path.relative_to(root))
            for node in ast.walk(ast.parse(path.read_text())):
                if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                        and node.func.id in ("hasattr", "getattr", "setattr")
                        and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant)):
                    out.append((rel, str(node.args[1].value), node.lineno))
    return out


def test_no_capability_is_found_by_attribute_name() -> None:
    probes = [p for p in literal_probes() if p[:2] not in NOT_CAPABILITIES]
    assert probes == [], "declare the capability in agc_rt/interfaces.py and use isinstance"


def test_the_checker_sees_a_probe(tmp_path: Path) -> None:
    (tmp_path / "agc_rt").mkdir()
    (tmp_path / "agc_rt" / "x.py").write_text('def f(hw):\n    return getattr(hw, "wait_sync", None)\n')
    assert literal_probes(tmp_path) == [("agc_rt/x.py", "wait_sync", 2)]


@pytest.mark.parametrize(("cls", "capabilities"), [
    (Cia402Hardware, {SyncSource, FaultResettable, EventSource, LinkReporter}),
    (SimHardware, set()),
])
def test_hardware_declares_its_capabilities(cls: type, capabilities: set[type]) -> None:
    for cap in (SyncSource, FaultResettable, EventSource, LinkReporter):
        has = all(callable(getattr(cls, m, None)) for m in _methods(cap))
        assert has == (cap in capabilities), f"{cls.__name__} and {cap.__name__}"


def _methods(protocol: type) -> list[str]:
    return [name for name, value in vars(protocol).items()
            if callable(value) and not name.startswith("_")]


def test_memory_sink_records_frames() -> None:
    assert isinstance(MemorySink(), FrameSink)


@pytest.mark.parametrize("pacer", [SteppedPacer(1e-3), PeriodicPacer(1e-3)])
def test_pacers_count_missed_periods_from_zero(pacer: object) -> None:
    assert (pacer.missed, pacer.overruns) == (0, 0)  # type: ignore[attr-defined]
