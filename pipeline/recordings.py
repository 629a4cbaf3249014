"""The recording list of params.yaml (`data.recordings`) against the campaign's radar/ folder.

dvc.yaml runs the per-recording stages (`ingest@<rec>`, `sync@<rec>`, ...) over that list;
check_inputs refuses a list that disagrees with the campaign. After adding (`dvc add`) or
removing a recording:

    python -m pipeline.recordings           # print the campaign's recordings and the difference
    python -m pipeline.recordings --write   # set data.recordings in params.yaml from the campaign

--write changes only the `data.recordings` lines of params.yaml.
"""

from __future__ import annotations

import sys

from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import write_text
from pipeline.core.recordings import campaign_recordings, check_names, set_recordings_text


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
    if ctx.args.write:
        text = ctx.args.params.read_text()
        out = set_recordings_text(text, found)
        if out != text:
            write_text(out, ctx.args.params)
            print(f"recordings: wrote data.recordings ({len(found)}) to {ctx.args.params}")
        else:
            print(f"recordings: {ctx.args.params} already up to date")
    elif found != listed:
        print("recordings: run with --write to update params.yaml", file=sys.stderr)
        sys.exit(1)


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "recordings",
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
