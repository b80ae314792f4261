"""Markdown tables of the safe-mode study from sweep.json files.

    python3 docs/safe-study/table.py SWEEP_DIR...

Each sweep varies control.safe last; each row is one value of the other
keys, the plain law beside the safe mode.
"""

import json
import sys
from pathlib import Path


def cell(p):
    lo, hi = p["violation_rate_ci95"]
    return (
        f"{p['bounds_violated_runs']}/{p['runs']} ({100 * lo:.2f} to {100 * hi:.2f} %), "
        f"{1000 * p['worst_margin']:+.1f} mm, {1000 * p['mean_time_outside']:.1f} ms, "
        f"{p['mean_max_final_standoff_error']:.3f} m"
        + (
            f", {p['mean_command_chatter']:.3f} m/s"
            if p.get("mean_command_chatter") is not None
            else ""
        )
    )


def table(path):
    sweep = json.loads((Path(path) / "sweep.json").read_text())
    keys = [a["key"] for a in sweep["vary"]]
    assert keys[-1] == "control.safe", keys
    rows = {}
    for p in sweep["points"]:
        *others, safe = p["values"]
        rows.setdefault(tuple(others), {})[safe] = p
    head = " | ".join(keys[:-1])
    print(f"| {head} | plain BLF | safe mode |")
    print("|" + "---|" * (len(keys) + 1))
    for values, pair in rows.items():
        shown = " | ".join(str(v) for v in values)
        print(f"| {shown} | {cell(pair[False])} | {cell(pair[True])} |")
    print()


if __name__ == "__main__":
    print("Each cell: runs crossing a bound (95 % Wilson interval of the rate), worst margin,")
    print("mean time outside the bounds, mean largest final standoff error, mean command chatter.\n")
    for d in sys.argv[1:]:
        print(f"### {Path(d).name}\n")
        table(d)
