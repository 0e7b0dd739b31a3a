"""The shipped Foxglove layout plots what a recorded log holds, for every controller kind."""

from __future__ import annotations

import json
import subprocess
import sys
from importlib import resources
from pathlib import Path
from typing import Any, Iterator

import pytest

from agc_rt import bringup
from agc_rt.config import load
from agc_rt.datalog.reader import LogScan

ROOT = Path(__file__).resolve().parents[2]


def layout() -> dict[str, Any]:
    text = resources.files("agc_rt").joinpath("datalog/layouts/agc.json").read_text()
    return json.loads(text)  # type: ignore[no-any-return]


def panels(node: Any) -> Iterator[dict[str, Any]]:
    if isinstance(node, dict):
        if node.get("type") == "panel":
            yield node
        for v in node.values():
            yield from panels(v)
    elif isinstance(node, list):
        for v in node:
            yield from panels(v)


@pytest.fixture(scope="module", params=["arc_lugre", "pid", "fuzzy_imc"])
def recorded(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[dict[str, str], dict[str, Any]]:
    """topic -> schema name, and the first cycle message, of a short recorded run."""
    path = tmp_path_factory.mktemp("layout") / f"{request.param}.mcap"
    cfg = load([], ["loop.clock=lockstep", "loop.duration=0.05", "log.writer=thread",
                    f"controller.kind={request.param}"], "step-10um")
    bringup.run(cfg, log_path=path)
    topics: dict[str, str] = {}
    first: dict[str, Any] = {}
    with LogScan(path) as scan:
        for m in scan.messages():
            ch = scan.channels[m.channel_id]
            topics[ch.topic] = scan.schemas[ch.schema_id].name
            if ch.topic == "/agc/cycle" and not first:
                first = json.loads(m.data)
        topics.update({ch.topic: scan.schemas[ch.schema_id].name for ch in scan.channels.values()})
    return topics, first


def test_every_plotted_path_is_in_the_log(recorded: tuple[dict[str, str], dict[str, Any]]) -> None:
    topics, cycle = recorded
    kinds = set()
    for panel in panels(layout()):
        kinds.add(panel["panelType"])
        values = [p["value"] for p in panel.get("config", {}).get("paths", [])]
        if panel["panelType"] in ("Plot", "StateTransitions"):
            assert values, panel["title"]
            topic, _, key = values[0].partition(".")
            assert topic in topics
            # each panel shows something for this controller (the error panel lists one series
            # per controller family; the others are all present)
            present = [v.partition(".")[2] in cycle for v in values]
            assert any(present), (panel["title"], values)
            if panel["title"] != "Tracking error":
                assert all(present), (panel["title"], values)
        if panel["panelType"] == "Log":
            assert topics[panel["config"]["topicToRender"]] == "foxglove.Log"
    assert kinds == {"Plot", "StateTransitions", "Log"}


def test_the_shipped_layout_is_what_the_builder_makes() -> None:
    pytest.importorskip("foxglove.layouts")
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "make_layout.py"), "--check"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
