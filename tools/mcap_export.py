"""Chosen /agc/cycle fields of an agc_rt log to CSV or .npz (``agc-log export`` as a script)::

    .venv/bin/python tools/mcap_export.py LOG.mcap out.npz --fields tick_t,meas_x,ref_x,applied_omega
"""

from __future__ import annotations

import argparse
import sys

from agc_rt.datalog.logtools import export
from agc_rt.datalog.schema import LogFormatError


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log")
    ap.add_argument("out", help="output file, .csv or .npz")
    ap.add_argument("--fields", default="", help="comma-separated cycle keys (default: all)")
    ap.add_argument("--start", type=float, default=None, help="from this log time [s]")
    ap.add_argument("--end", type=float, default=None, help="up to this log time [s]")
    args = ap.parse_args()
    try:
        n, keys, note = export(args.log, args.out, [k for k in args.fields.split(",") if k],
                               args.start, args.end)
    except LogFormatError as err:
        print(f"mcap_export: error: {err}", file=sys.stderr)
        return 3
    print(f"wrote {n} rows x {len(keys)} fields to {args.out}")
    if note:
        print(f"mcap_export: warning: {note}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
