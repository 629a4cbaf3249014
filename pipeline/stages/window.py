"""Stage `window`, campaign-wide: the split checked, the oversampled copies, the feature scale
and the index over every recording's packed samples.

Each recording's stages `split` and `pack` (recordings/<rec>/dvc.yaml) assigned its time blocks
and packed its samples (processed/packed/<rec>/: raw inputs, its own row numbers). This stage,
once for the campaign and cheap beside them:

- checks the campaign's split as a whole (every class's validation share within
  [split.class_val_min, split.class_val_max]; reports/data/split.json);
- replicates training windows that hold airplane returns until those are
  `oversample.airplane_fraction` of the training returns, and packs those copies with their
  own RNG (processed/windows/copies/, reports/data/oversample.json);
- fits the feature scale, the `window.scale_percentile` percentile of |value| over the
  training returns, for the paper's inputs (meta.json) and the extra ones (extra_meta.json);
- writes processed/windows/{train,val,val_all}/index.json over every recording's shards, with
  what the reader applies (pipeline.core.dataset.shards): the scale, each recording's first row in
  processed/labeled/points (point_index reads campaign-wide) and, for train, the order by
  (recording, window, copy). So adding a flight packs only its own samples: the others'
  shards stay as they are while the scale and the oversampling move.

The work is pipeline.core.dataset.windowing, over the per-recording pieces of
pipeline.core.dataset.window.

Outputs: processed/windows/ (train/, val/, val_all/, copies/, train_samples.parquet,
meta.json, extra_meta.json), processed/split/_manifest.json, reports/data/{split,oversample,
window}.json.
"""

from __future__ import annotations

from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.dataset.windowing import run_window


def run(ctx: StageContext) -> None:
    run_window(ctx.root, ctx.params.window, ctx.params.split, ctx.params.oversample)


def main(argv: list[str] | None = None) -> None:
    stage_main("window", __doc__, run, argv)


if __name__ == "__main__":
    main()
