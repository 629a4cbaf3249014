"""Validate params.yaml (every section, unknown ones included) and the campaign before any
stage runs.

DVC removes a stage's outputs when it starts that stage, so a typo found by the stage itself
has already cost its outputs (a trained model, dvclive's logs). Every stage depends on this
stage's output; DVC runs it first and stops when it fails, before anything is removed. Its
output is the same bytes whenever the inputs are valid, so it never makes another stage rerun.

  python -m pipeline.check_params                 # params.yaml and the campaign
  python -m pipeline.check_params --no-campaign   # params.yaml only (before `simulate`)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pipeline.core.campaign import CampaignError
from pipeline.core.io import write_json
from pipeline.core.params import SCHEMA_VERSION, ParamsError, check_against_campaign, load_params

PARAMS_OK = Path("reports/checks/params.json")
INPUTS_OK = Path("reports/checks/inputs.json")


def run(params_path: Path, out_root: Path, campaign: Path | None, with_campaign: bool) -> Path:
    params = load_params(params_path)
    if not with_campaign:
        out = out_root / PARAMS_OK
        write_json({"check": "params.yaml", "ok": True, "schema_version": SCHEMA_VERSION}, out)
        return out
    check_against_campaign(params, campaign)
    out = out_root / INPUTS_OK
    write_json(
        {"check": "params.yaml + campaign", "ok": True, "schema_version": SCHEMA_VERSION}, out
    )
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        prog="python -m pipeline.check_params", description=__doc__.strip().split("\n")[0]
    )
    ap.add_argument("--params", type=Path, default=Path("params.yaml"), help="params file")
    ap.add_argument("--out-root", type=Path, default=Path("."), help="root for reports/")
    ap.add_argument("--campaign", type=Path, default=None, help="default: data.campaign")
    ap.add_argument(
        "--no-campaign", action="store_true", help="check params.yaml only (before simulate)"
    )
    args = ap.parse_args(argv)
    try:
        out = run(args.params, args.out_root, args.campaign, not args.no_campaign)
    except (ParamsError, CampaignError) as exc:
        print(f"check_params: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"check_params: ok -> {out}")


if __name__ == "__main__":
    main()
