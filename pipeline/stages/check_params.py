"""Validate params.yaml (every section, unknown ones included) and the campaign before any
stage runs.

DVC removes a stage's outputs when it starts that stage, so a typo found by the stage itself
has already cost its outputs (a trained model, dvclive's logs). Every stage depends on this
stage's output; DVC runs it first and stops when it fails, before anything is removed. Its
output is the same bytes whenever the inputs are valid and numpy's SIMD dispatch is the same
(core.base.cpu_dispatch: it decides the last bits of numpy's results), so it reruns the other stages
only when that dispatch changes.

  python -m pipeline.stages.check_params                 # params.yaml and the campaign
  python -m pipeline.stages.check_params --no-campaign   # params.yaml only (before `simulate`)
"""

from __future__ import annotations

import sys

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.cpu_dispatch import numpy_dispatch
from pipeline.core.base.files import write_json
from pipeline.core.base.params import SCHEMA_VERSION
from pipeline.core.inputs.input_checks import check_against_campaign
from pipeline.core.inputs.recordings import check_generalise_fits, check_recording_stages

PARAMS_OK = paths.CHECK_PARAMS
INPUTS_OK = paths.CHECK_INPUTS


def run(ctx: StageContext) -> None:
    # ctx.params is params.yaml parsed and validated (stage_main); a bad key never gets here.
    record = {"ok": True, "schema_version": SCHEMA_VERSION, "numpy_dispatch": numpy_dispatch()}
    if ctx.args.no_campaign:
        out = ctx.path(PARAMS_OK)
        write_json({"check": "params.yaml", **record}, out)
    else:
        listed = list(ctx.params.data.recordings)
        check_against_campaign(ctx.campaign, ctx.params.evaluate.bev_recording, listed)
        check_recording_stages(ctx.root, listed, str(ctx.params.data.campaign))
        check_generalise_fits(ctx.campaign, ctx.params.generalise, ctx.params.simulate.out)
        out = ctx.path(INPUTS_OK)
        write_json({"check": "params.yaml + campaign", **record}, out)
    print(f"check_params: ok -> {out}")


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "check_params",
        __doc__,
        run,
        argv,
        uses_campaign=True,
        add_arguments=lambda ap: ap.add_argument(
            "--no-campaign", action="store_true", help="check params.yaml only (before simulate)"
        ),
    )


if __name__ == "__main__":
    main(sys.argv[1:])
