# The pipeline (DESIGN.md): simulate -> ingest -> sync -> label_* -> merge_labels
#   -> split -> oversample -> window -> train* -> evaluate; characterise after merge_labels.
plots:
  # reports/plots/confusion_<model>.csv: one definition for every model (below, in evaluate)
  - reports/figures

stages:
  ingest:
    cmd: python -m pipeline.ingest
    deps:
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/flightlog.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/radar_mcap.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/ingest.py
      - ${data.campaign}
    params:
      - data
    outs:
      - processed/ingest/points
      - processed/ingest/poses
      - reports/data/ingest.json:
          cache: false

  sync:
    cmd: python -m pipeline.sync
    deps:
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/gate.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/core/synchronise.py
      - pipeline/sync.py
      - processed/ingest/points
      - processed/ingest/poses
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - sync
      - gate
    outs:
      - processed/sync/points
      - reports/data/sync.json:
          cache: false

  label_gps:
    cmd: python -m pipeline.label_gps
    deps:
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/gate.py
      - pipeline/core/gps_labels.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/label_gps.py
      - processed/sync/points
      - processed/ingest/poses
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - gate
    outs:
      - processed/labels/gps.parquet
      - reports/labels/gps.json:
          cache: false

  label_region:
    cmd: python -m pipeline.label_region
    deps:
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/regions.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/label_region.py
      - processed/sync/points
      - ${data.campaign}
    params:
      - data
    outs:
      - processed/labels/region.parquet
      - reports/labels/region.json:
          cache: false

  merge_labels:
    cmd: python -m pipeline.merge_labels
    deps:
      - pipeline/core/boxes.py
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/label_report.py
      - pipeline/core/merge.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/merge_labels.py
      - processed/ingest/points
      - processed/sync/points
      - processed/labels/gps.parquet
      - processed/labels/region.parquet
      - ${data.campaign}
    params:
      - data
      - merge_labels
    outs:
      - processed/labeled/points
      - reports/labels/dataset.md:
          cache: false
      - reports/labels/dataset.json:
          cache: false
      - reports/labels/quality.md:
          cache: false
    metrics:
      - reports/labels/quality.json:
          cache: false

  characterise:
    cmd: python -m pipeline.characterise
    deps:
      - pipeline/characterise.py
      - pipeline/core/campaign.py
      - pipeline/core/characterisation.py
      - pipeline/core/cli.py
      - pipeline/core/figures/characterisation.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/progress.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - processed/labeled/points
      - processed/sync/points
      - processed/ingest/poses
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - characterise
    outs:
      - reports/characterisation:
          cache: false

  split:
    cmd: python -m pipeline.split
    deps:
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/core/splitting.py
      - pipeline/split.py
      - processed/labeled/points
    params:
      - split
      - window.length_ms
    outs:
      - processed/split
      - reports/data/split.json:
          cache: false

  oversample:
    cmd: python -m pipeline.oversample
    deps:
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/oversampling.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/oversample.py
      - processed/split
    params:
      - oversample
    outs:
      - processed/oversample
      - reports/data/oversample.json:
          cache: false

  window:
    cmd: python -m pipeline.window
    deps:
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/registry.py
      - pipeline/core/samples.py
      - pipeline/core/schema.py
      - pipeline/core/windows.py
      - pipeline/window.py
      - processed/labeled/points
      - processed/split
      - processed/oversample
    params:
      - window
    outs:
      - processed/windows
      - reports/data/window.json:
          cache: false

  train:
    cmd: python -m pipeline.train
    deps:
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/metrics.py
      - pipeline/core/model.py
      - pipeline/core/model_io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/runtime.py
      - pipeline/core/samples.py
      - pipeline/core/schema.py
      - pipeline/core/training.py
      - pipeline/train.py
      - processed/windows
    params:
      - train
    outs:
      - models/pointnet
    # dvclive writes these (Live(dvcyaml=None): it never edits this file)
    metrics:
      - dvclive/train/metrics.json:
          cache: false
    plots:
      - dvclive/train/plots/metrics:
          x: step
          cache: false

  train_baselines:
    cmd: python -m pipeline.baselines
    deps:
      - pipeline/baselines.py
      - pipeline/core/baselines.py
      - pipeline/core/cli.py
      - pipeline/core/io.py
      - pipeline/core/model.py
      - pipeline/core/model_io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/runtime.py
      - pipeline/core/samples.py
      - pipeline/core/schema.py
      - processed/windows
    params:
      - baselines
    outs:
      - models/random_forest
      - models/xgboost

  evaluate:
    cmd: python -m pipeline.evaluate
    deps:
      - pipeline/core/cli.py
      - pipeline/core/evaluation.py
      - pipeline/core/figures/evaluation.py
      - pipeline/core/io.py
      - pipeline/core/metrics.py
      - pipeline/core/model.py
      - pipeline/core/model_io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/progress.py
      - pipeline/core/registry.py
      - pipeline/core/report_tables.py
      - pipeline/core/runtime.py
      - pipeline/core/samples.py
      - pipeline/core/schema.py
      - pipeline/evaluate.py
      - models/pointnet
      - models/random_forest
      - models/xgboost
      - processed/windows
      - processed/labeled/points
      - reports/labels/dataset.md
      - reports/labels/quality.md
    params:
      - evaluate
    outs:
      - reports/comparison.md:
          cache: false
      - reports/comparison.csv:
          cache: false
      - reports/data/evaluate.json:
          cache: false
      - reports/pointnet:
          cache: false
      - reports/random_forest:
          cache: false
      - reports/xgboost:
          cache: false
      - reports/figures:
          cache: false
      - reports/report.md:
          cache: false
    plots:
      - reports/plots:
          cache: false
          template: confusion_normalized
          x: predicted
          y: actual
          x_label: predicted class
          y_label: true class
    metrics:
      - reports/metrics.json:
          cache: false
