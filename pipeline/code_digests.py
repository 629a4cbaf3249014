"""Stage `code_digests`: what code each per-recording stage runs, one small file per stage.

For each stage of recordings/stages.template.yaml, the sha256 of every project file in the
import closure of the module(s) its command runs (pipeline.core.code_digest). The
per-recording stages depend on their processed/code/<stage>.json rather than on each module:
their dvc.lock files stay small (DVC parses every recording's lock before it runs anything),
and editing a module still reruns exactly the stages that import it, since only their digests
change. This stage depends on all of pipeline/ and takes about a second.

Outputs: processed/code/<stage>.json, one per template stage.
"""

from __future__ import annotations

from pipeline.core import paths
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.code_digest import CODE_ROOT, stage_digest, stage_modules
from pipeline.core.io import write_json


def run(ctx: StageContext) -> None:
    template = CODE_ROOT / paths.RECORDING_STAGES_TEMPLATE
    for stage, modules in stage_modules(template).items():
        digest = stage_digest(modules)
        write_json(digest, ctx.path(paths.code_digest(stage)))
        print(f"code_digests: {stage}: {len(digest['files'])} files of {', '.join(modules)}")


def main(argv: list[str] | None = None) -> None:
    stage_main("code_digests", __doc__, run, argv)


if __name__ == "__main__":
    main()
