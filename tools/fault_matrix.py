"""Run the fault-injection matrix (tests/reliability) and print its table as measured, in the
markdown of RELIABILITY.md.

    .venv/bin/python tools/fault_matrix.py            # runs pytest on tests/reliability, prints
    .venv/bin/python tools/fault_matrix.py --json m.json

The figures come from the tests' own measurements (``AGC_MATRIX_OUT``): what the plant side
showed (the simulated mill's SYNC record, or the logged measurements), not the loop's opinion.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULES = ["tests/reliability/test_fault_matrix.py", "tests/reliability/test_process_faults.py"]


def table(rows: list[dict]) -> str:
    out = ["| fault | sim | detected by (rule) | reaction | cycles to trip | cycles to safe | "
           "cycles logged / run | data lost |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        def cell(key: str) -> str:
            v = r.get(key)
            return "-" if v is None else str(v)
        logged = f"{r['logged']} / {r['ran']}" if r.get("ran") is not None else str(r.get("logged"))
        lost = r.get("lost")
        lost_s = "none" if lost == 0 else str(lost)
        out.append(f"| {r['fault']} | {r.get('hw', 'can')} | `{r['rule']}` | {r['reaction']} | "
                   f"{cell('detect_cycles')} | {cell('safe_cycles')} | {logged} | {lost_s} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, default=None, help="also keep the raw figures here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "matrix.json"
        env = {**os.environ, "AGC_MATRIX_OUT": str(out)}
        code = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                                *MODULES], cwd=ROOT, env=env)
        rows = json.loads(out.read_text()) if out.exists() else []
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    print(table(rows))
    return code


if __name__ == "__main__":
    sys.exit(main())
