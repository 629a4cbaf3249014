"""Stage `code_digests`: the code and the parameters each per-recording stage runs with.

For each stage of recordings/stages.template.yaml, one small file: the sha256 of every
project file in the import closure of the module(s) its command runs, and the values of the
params.yaml keys it lists under `meta: params:` (pipeline.core.base.code_digests). The
per-recording stages depend on their processed/code/<stage>.json rather than on each module
and on params.yaml: their dvc.lock files stay small (DVC parses every recording's lock before
it runs anything) and DVC does not parse params.yaml once per recording and stage, while
editing a module or a parameter still reruns exactly the stages that use it, since only
their digests change. This stage depends on all of pipeline/, tracks the union of those
parameters (dvc.yaml; a test keeps the two lists equal) and takes about a second.

Outputs: processed/code/<stage>.json, one per template stage.
"""

from __future__ import annotations

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.code_digests import (
    CODE_ROOT,
    param_values,
    stage_digest,
    stage_modules,
    stage_params,
)
from pipeline.core.base.files import write_json
from pipeline.core.base.yaml_safe import load_yaml


def run(ctx: StageContext) -> None:
    template = CODE_ROOT / paths.RECORDING_STAGES_TEMPLATE
    params_file = ctx.args.params
    raw_params = load_yaml(params_file)
    keys = stage_params(template)
    for stage, modules in stage_modules(template).items():
        values = param_values(raw_params, keys[stage], params_file)
        digest = stage_digest(modules, params=values)
        write_json(digest, ctx.path(paths.code_digest(stage)))
        print(
            f"code_digests: {stage}: {len(digest['files'])} files of {', '.join(modules)}; "
            f"params {', '.join(values)}"
        )


def main(argv: list[str] | None = None) -> None:
    stage_main("code_digests", __doc__, run, argv)


if __name__ == "__main__":
    main()
