"""radar-hazard: the user tools behind one command.

    radar-hazard <tool> [options]      # radar-hazard <tool> --help for a tool's options

Each tool is also `python -m pipeline.tools.<module>`; the DVC stages are
`python -m pipeline.stages.<stage>` and run through `dvc repro`.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import sys
from pathlib import Path

# subcommand -> module of pipeline.tools
TOOLS = {
    "doctor": "doctor",
    "predict": "predict",
    "review": "review",
    "export": "export",
    "backfill": "backfill",
    "recordings": "recordings",
    "sweep-report": "sweep_report",
    "ablation": "ablation",
    "crossval": "crossval",
    "restore-outputs": "restore_outputs",
}


def summary(module: str) -> str:
    """The first line of a tool's docstring, read without importing it (torch is slow to load)."""
    path = Path(__file__).with_name(f"{module}.py")
    doc = ast.get_docstring(ast.parse(path.read_text())) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="radar-hazard",
        description=__doc__.strip(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = ap.add_subparsers(dest="tool", metavar="<tool>", required=True)
    for name, module in TOOLS.items():
        # the tool parses its own options: everything after its name is passed on
        sub.add_parser(name, help=summary(module), add_help=False)
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = build_parser()
    if not argv or argv[0] not in TOOLS:
        ap.parse_args(argv)  # prints the help, or the error naming the unknown tool
        return 2
    module = importlib.import_module(f"pipeline.tools.{TOOLS[argv[0]]}")
    return module.main(argv[1:]) or 0


if __name__ == "__main__":
    sys.exit(main())
