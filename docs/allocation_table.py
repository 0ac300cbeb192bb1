"""The fault-survival table of docs/allocation.md from campaign results (``results.jsonl``).

    tiltsitl campaign run faults --out campaigns/faults
    tiltsitl campaign run faults-hover --out campaigns/faults-hover
    python docs/allocation_table.py campaigns/faults/results.jsonl campaigns/faults-hover/results.jsonl

One table per scenario: a row per kind of fault (each flown on every actuator of its kind), a
column per law and allocation (fault-unaware / fault-aware); a cell is the number of stable
flights over the actuators tried and the largest position error among those flights (m).
"""

from __future__ import annotations

import json
import re
import sys
from collections import defaultdict


def kind_of(faults: list[str]) -> str:
    """``"motor 3 loss 30% at 10"`` -> ``"motor N loss 30%"`` (the actuator's number dropped)."""
    if not faults:
        return "no fault"
    return "; ".join(re.sub(r"^(motor|servo) \d+ (.*?) at [\d.]+$", r"\1 N \2", f) for f in faults)


def table(rows: list[dict]) -> str:
    laws = list(dict.fromkeys(r["law"] for r in rows))
    kinds = list(dict.fromkeys(kind_of(r["faults"]) for r in rows))
    cells: dict = defaultdict(list)
    for r in rows:
        cells[(kind_of(r["faults"]), r["law"], int(r["fault_aware"]))].append(r)
    head = ["fault (on each actuator)"] + [f"{law} {'aware' if a else 'unaware'}" for law in laws for a in (0, 1)]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for kind in kinds:
        line = [kind]
        for law in laws:
            for aware in (0, 1):
                rs = cells[(kind, law, aware)]
                if not rs:
                    line.append("")
                    continue
                ok = sum(bool(r["stable"]) for r in rs)
                worst = max(float("inf") if r["pos_err_max_m"] is None else r["pos_err_max_m"] for r in rs)
                shown = f"{worst:.3f} m" if worst < 10 else "diverged"
                line.append(f"{ok}/{len(rs)}, {shown}")
        out.append("| " + " | ".join(line) + " |")
    return "\n".join(out)


def main(paths: list[str]) -> int:
    if not paths:
        print(__doc__, file=sys.stderr)
        return 2
    for path in paths:
        with open(path, encoding="utf-8") as fh:
            rows = [json.loads(line) for line in fh if line.strip()]
        scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
        for sc in scenarios:
            print(f"`{sc}` ({path}):\n")
            print(table([r for r in rows if r["scenario"] == sc]))
            print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
