# The pipeline (DESIGN.md): simulate -> ingest -> sync -> label_* -> merge_labels
#   -> split -> oversample -> window -> train* -> evaluate; characterise after merge_labels.
plots:
  - dvclive/train/plots/metrics:
      x: step
  - Confusion pointnet:
      template: confusion
      x: predicted
      y: actual
      y_label: true class
      x_label: predicted class
      title: PointNet confusion (all returns)
      y:
        reports/plots/confusion_pointnet.csv: actual
  - Confusion pointnet (normalised):
      template: confusion_normalized
      x: predicted
      y:
        reports/plots/confusion_pointnet.csv: actual
  - reports/figures

stages:
  ingest:
    cmd: python -m pipeline.ingest
    deps:
      - pipeline/ingest.py
      - pipeline/campaign.py
      - pipeline/geo.py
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
      - pipeline/sync.py
      - pipeline/geo.py
      - processed/ingest/points
      - processed/ingest/poses
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - sync
      - label_gps
    outs:
      - processed/sync/points
      - reports/data/sync.json:
          cache: false

  label_gps:
    cmd: python -m pipeline.label_gps
    deps:
      - pipeline/label_gps.py
      - processed/sync/points
      - ${data.campaign}/campaign.yaml
    params:
      - label_gps
    outs:
      - processed/labels/gps.parquet

  label_region:
    cmd: python -m pipeline.label_region
    deps:
      - pipeline/label_region.py
      - processed/sync/points
      - ${data.campaign}
    params:
      - data
    outs:
      - processed/labels/region.parquet

  merge_labels:
    cmd: python -m pipeline.merge_labels
    deps:
      - pipeline/merge_labels.py
      - pipeline/label_report.py
      - processed/ingest/points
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
      - processed/labeled/points
      - processed/sync/points
      - processed/ingest/poses
    params:
      - characterise
    outs:
      - reports/characterisation:
          cache: false

  split:
    cmd: python -m pipeline.split
    deps:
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
      - pipeline/window.py
      - processed/labeled/points
      - processed/split
      - processed/oversample
    params:
      - window
    outs:
      - processed/windows

  train:
    cmd: python -m pipeline.train
    deps:
      - pipeline/train.py
      - pipeline/model.py
      - processed/windows
    params:
      - train
    outs:
      - models/pointnet
    metrics:
      - dvclive/train/metrics.json:
          cache: false
    plots:
      - dvclive/train/plots:
          cache: false

  train_baselines:
    cmd: python -m pipeline.baselines
    deps:
      - pipeline/baselines.py
      - processed/windows
    params:
      - baselines
    outs:
      - models/random_forest
      - models/xgboost

  evaluate:
    cmd: python -m pipeline.evaluate
    deps:
      - pipeline/evaluate.py
      - models/pointnet
      - models/random_forest
      - models/xgboost
      - processed/windows
      - processed/labeled/points
    params:
      - evaluate
    outs:
      - reports/pointnet:
          cache: false
      - reports/random_forest:
          cache: false
      - reports/xgboost:
          cache: false
      - reports/figures:
          cache: false
      - reports/plots:
          cache: false
      - reports/report.md:
          cache: false
    metrics:
      - reports/metrics.json:
          cache: false
