"""The recording list of params.yaml (`data.recordings`) against the campaign's radar/ folder,
and the per-recording dvc.yaml files against that list.

Each listed recording has its stages in recordings/<recording>/dvc.yaml (written from
recordings/stages.template.yaml); check_inputs refuses a list that disagrees with the
campaign, or files that disagree with the list or the template. After adding (`dvc add`) or
removing a recording, or editing the template:

    python -m pipeline.tools.recordings           # print the differences (exit 1 when there are
    any)
    python -m pipeline.tools.recordings --write   # set data.recordings from the campaign, then
    write
                                            # recordings/<rec>/dvc.yaml (remove the gone ones)
    python -m pipeline.tools.recordings --write --campaign raw/<name>
        # switch to another campaign: data.campaign too, and (not a simulated campaign)
        # generalise.seeds and generalise.sites: [] (those protocols are the simulator's)

--write changes only the `data.recordings` lines of params.yaml (with --campaign also
`data.campaign`, `generalise.seeds` and `generalise.sites`), and in recordings/ only the
dvc.yaml (and a removed recording's dvc.lock) that are out of step. Afterwards `dvc repro` and `dvc
exp run -S
data.campaign=<the same folder>` both pass check_inputs.
"""

from __future__ import annotations

import sys

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import write_text
from pipeline.core.inputs.recordings import (
    campaign_recordings,
    check_names,
    is_simulated,
    recording_stages_diff,
    set_param_text,
    set_recordings_text,
    write_recording_stages,
)


def run(ctx: StageContext) -> None:
    found = campaign_recordings(ctx.campaign)
    check_names(found, str(ctx.campaign / "radar"))
    listed = list(ctx.params.data.recordings)
    new, gone = sorted(set(found) - set(listed)), sorted(set(listed) - set(found))
    print(f"recordings: {len(found)} in {ctx.campaign / 'radar'}, {len(listed)} in params.yaml")
    for n in new:
        print(f"  + {n}")
    for n in gone:
        print(f"  - {n}")
    campaign = str(ctx.campaign).rstrip("/")
    switch = campaign != str(ctx.params.data.campaign).rstrip("/")
    if ctx.args.write:
        text = ctx.args.params.read_text()
        out = set_recordings_text(text, found)
        if switch:
            out = set_param_text(out, "data", "campaign", campaign)
            print(f"recordings: data.campaign {ctx.params.data.campaign} -> {campaign}")
        for key in ("seeds", "sites"):
            values = list(getattr(ctx.params.generalise, key))
            if values and not is_simulated(campaign, ctx.params.simulate.out):
                out = set_param_text(out, "generalise", key, [])
                print(
                    f"recordings: generalise.{key} {values} -> [] ({campaign} is not "
                    "simulated: the simulated unseen-flight and unseen-site protocols would "
                    "score another radar; name your own unseen campaigns in "
                    "generalise.campaigns)"
                )
        if out != text:
            write_text(out, ctx.args.params)
            print(f"recordings: wrote data.recordings ({len(found)}) to {ctx.args.params}")
        else:
            print(f"recordings: {ctx.args.params} already up to date")
        changed = write_recording_stages(ctx.root, found, campaign)
        _print_stages(changed, {"missing": "wrote", "stale": "rewrote", "extra": "removed"})
        return
    stages = recording_stages_diff(ctx.root, listed, campaign)
    _print_stages(stages, {"missing": "no", "stale": "out of date", "extra": "not listed:"})
    if found != listed or any(stages.values()):
        print("recordings: run with --write to update them", file=sys.stderr)
        sys.exit(1)


def _print_stages(diff: dict[str, list[str]], words: dict[str, str]) -> None:
    """One line per group of recordings/<rec>/dvc.yaml files (missing, stale, extra)."""
    for key, word in words.items():
        if diff[key]:
            print(f"recordings: {word} {paths.RECORDINGS_DIR}/<rec>/dvc.yaml for {diff[key]}")


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "pipeline.tools.recordings",
        __doc__,
        run,
        argv,
        uses_campaign=True,
        add_arguments=lambda ap: ap.add_argument(
            "--write", action="store_true", help="set data.recordings in the params file"
        ),
    )


if __name__ == "__main__":
    main()
