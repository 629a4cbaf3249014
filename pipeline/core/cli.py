"""The command line every data stage shares; its defaults are what `dvc repro` runs.

`--campaign` and `--out-root` let a user (or a test, or a benchmark) run one stage on another
campaign into another folder without touching params.yaml.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def stage_args(argv: list[str] | None, stage: str, doc: str | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog=f"python -m pipeline.{stage}", description=(doc or "").strip().split("\n")[0]
    )
    ap.add_argument(
        "--campaign",
        type=Path,
        default=None,
        help="campaign folder (default: params data.campaign)",
    )
    ap.add_argument(
        "--out-root", type=Path, default=Path("."), help="root for processed/ and reports/"
    )
    ap.add_argument(
        "--params",
        type=Path,
        default=Path("params.yaml"),
        help="params file (default: params.yaml)",
    )
    return ap.parse_args(argv)
