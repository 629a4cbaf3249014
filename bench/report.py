"""Regenerate the tables of docs/BENCHMARKS.md from bench/results/*.json.

    python bench/report.py [--check]

Each results file becomes one table between the markers ``<!-- bench:<name> -->`` and
``<!-- /bench:<name> -->`` in docs/BENCHMARKS.md (the prose around them stays); a file
without markers gets them appended at the end. Every row names the machine (CPU model and
the flags that matter) and the matmul peak measured in the same run. ``--check`` fails
(exit 1) when the document is not what the results files give.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "BENCHMARKS.md"
RESULTS = REPO / "bench" / "results"


def _cell(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}"
    if isinstance(v, (list, tuple)):
        return ", ".join(_cell(x) for x in v)
    return "" if v is None else str(v)


def table(rec: dict, best: dict[str, float]) -> str:
    """One markdown table: the bench's columns, then the machine and the run's peak.

    ``best`` is the highest fp32 peak any results file measured on each machine: the run's
    own peak against it says how much of the CPU the run had."""
    cols = rec["columns"]
    peak = rec["matmul_peak_gflops"]
    head = [
        *cols.values(),
        "machine",
        "matmul peak, same run (GFLOP/s)",
        "of the machine's best peak",
        "shared",
    ]
    lines = [
        "| " + " | ".join(head) + " |",
        "|" + "|".join("---:" if i < len(cols) and i else "---" for i in range(len(head))) + "|",
    ]
    ptxt = ", ".join(f"{k} {v:.0f}" for k, v in peak.items())
    load = "/".join(f"{x:.1f}" for x in rec["load_average"])
    shared = f"{'yes' if rec['shared'] else 'no'} (load {load})"
    label = rec["machine"]["label"]
    frac = f"{100 * peak['fp32'] / best[label]:.0f} %" if "fp32" in peak and best.get(label) else ""
    for r in rec["rows"]:
        cells = [_cell(r.get(k)) for k in cols]
        lines.append("| " + " | ".join([*cells, label, ptxt, frac, shared]) + " |")
    foot = f"\n`{rec['command'].strip()}`, {rec['date']}, {rec['wall_s']:.0f} s."
    if rec.get("note"):
        foot += " " + rec["note"]
    return "\n".join(lines) + "\n" + foot + "\n"


def best_peaks(records: dict[str, dict]) -> dict[str, float]:
    """The highest fp32 matmul peak measured on each machine, start or end of any run."""
    best: dict[str, float] = {}
    for rec in records.values():
        runs = rec.get("matmul_peak_start_end", {}).get("fp32", [])
        runs = runs or [rec["matmul_peak_gflops"].get("fp32", 0.0)]
        label = rec["machine"]["label"]
        best[label] = max(best.get(label, 0.0), *runs)
    return best


def render(doc: str, records: dict[str, dict]) -> str:
    best = best_peaks(records)
    for name, rec in sorted(records.items()):
        begin, end = f"<!-- bench:{name} -->", f"<!-- /bench:{name} -->"
        block = f"{begin}\n{table(rec, best)}{end}"
        pat = re.compile(re.escape(begin) + r".*?" + re.escape(end), re.S)
        if pat.search(doc):
            doc = pat.sub(lambda _m, b=block: b, doc)
        else:
            doc = doc.rstrip("\n") + f"\n\n## {name}\n\n{block}\n"
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="bench/report.py",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--check", action="store_true", help="exit 1 if the document is stale")
    ap.add_argument("--doc", type=Path, default=DOC)
    ap.add_argument("--results", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    records = {p.stem: json.loads(p.read_text()) for p in sorted(a.results.glob("*.json"))}
    old = a.doc.read_text() if a.doc.exists() else "# Benchmarks\n"
    new = render(old, records)
    if a.check:
        if new != old:
            print(f"{a.doc} is not what {a.results} gives: run python bench/report.py")
            return 1
        return 0
    a.doc.write_text(new)
    print(f"{a.doc}: {len(records)} tables")
    return 0


if __name__ == "__main__":
    sys.exit(main())
