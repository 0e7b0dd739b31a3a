"""Write the Foxglove layout shipped with agc_rt (``agc_rt/datalog/layouts/agc.json``).

The file is committed; this script is how it is made, with foxglove-sdk's layout builder
(``pip install 'agc_rt[plant]'``)::

    python tools/make_layout.py            # rewrites the file
    python tools/make_layout.py --check    # exit 1 if the committed file differs

In Foxglove: layout menu -> "Import from file..." and pick the file; it works on a recorded log
(open the .mcap) and on the live server (``live.enabled: true``, open ws://127.0.0.1:8765),
because both carry the same topics and schemas. Every path it plots is checked against a
recorded log by ``tests/unit/test_layout.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

LAYOUT = Path(__file__).resolve().parent.parent / "agc_rt" / "datalog" / "layouts" / "agc.json"
CYCLE = "/agc/cycle"

#: (panel title, y-axis label, [(cycle key, legend label)])
PLOTS = [
    ("Position and reference", "m", [("meas_x", "position x"), ("ref_x", "reference x_d")]),
    # the tracking error is a controller internal: e1 = x - x_d (ARC), e = x_d - x (PID, fuzzy IMC)
    ("Tracking error", "m", [("diag_e1", "e1 = x - x_d (arc)"), ("diag_e", "e = x_d - x (pid, fuzzy)")]),
    ("Chamber pressures", "Pa", [("meas_p_a", "p_a"), ("meas_p_b", "p_b")]),
    ("Motor speed", "rad/s", [("applied_omega", "applied"), ("raw_omega", "controller (raw)"),
                              ("meas_omega", "measured")]),
]


def build() -> str:
    import foxglove.layouts as fl

    def plot(title: str, unit: str, series: list[tuple[str, str]]) -> object:
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=f"{CYCLE}.{key}", label=label) for key, label in series],
            y_axis_label=unit, show_legend=True))

    verdict = fl.StateTransitionsPanel(title="Verdict (0 OK, 1 HOLD, 2 TRIP, 3 IDLE)",
                                       config=fl.StateTransitionsConfig(paths=[
                                           fl.StateTransitionsSeries(value=f"{CYCLE}.verdict",
                                                                     label="verdict")]))
    events = fl.LogPanel(title="Events and trips", config=fl.LogConfig(topic_to_render="/agc/log"))
    plots = [fl.SplitItem(proportion=1, content=plot(*p)) for p in PLOTS]
    layout = fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=fl.SplitContainer(direction="column", items=plots)),
        fl.SplitItem(proportion=1, content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=1, content=verdict),
            fl.SplitItem(proportion=2, content=events)])),
    ]))
    return json.dumps(json.loads(layout.to_json()), indent=2, sort_keys=True) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare instead of writing")
    args = ap.parse_args()
    text = build()
    if args.check:
        same = LAYOUT.exists() and LAYOUT.read_text() == text
        print(f"{LAYOUT.name}: {'up to date' if same else 'DIFFERS (run tools/make_layout.py)'}")
        return 0 if same else 1
    LAYOUT.parent.mkdir(parents=True, exist_ok=True)
    LAYOUT.write_text(text)
    print(f"wrote {LAYOUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
