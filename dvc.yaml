# The pipeline (DESIGN.md): simulate -> ingest -> sync -> label_* -> merge_labels
#   -> split -> oversample -> window -> train* -> evaluate; characterise after merge_labels.
plots:
  - confusion_pointnet:
      template: confusion
      title: PointNet confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_pointnet.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_pointnet_normalized:
      template: confusion_normalized
      title: PointNet confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_pointnet.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_random_forest:
      template: confusion
      title: Random Forest confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_random_forest.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_random_forest_normalized:
      template: confusion_normalized
      title: Random Forest confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_random_forest.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_xgboost:
      template: confusion
      title: XGBoost confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_xgboost.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_xgboost_normalized:
      template: confusion_normalized
      title: XGBoost confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_xgboost.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_pointnet_pose_free:
      template: confusion
      title: PointNet without the host pose confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_pointnet_pose_free.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_pointnet_pose_free_normalized:
      template: confusion_normalized
      title: PointNet without the host pose confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_pointnet_pose_free.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_random_forest_paper:
      template: confusion
      title: Random Forest (paper's five inputs) confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_random_forest_paper.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_random_forest_paper_normalized:
      template: confusion_normalized
      title: Random Forest (paper's five inputs) confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_random_forest_paper.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_xgboost_paper:
      template: confusion
      title: XGBoost (paper's five inputs) confusion (all_returns, counts)
      x: predicted
      y:
        reports/plots/confusion_xgboost_paper.csv: actual
      x_label: predicted class
      y_label: true class
  - confusion_xgboost_paper_normalized:
      template: confusion_normalized
      title: XGBoost (paper's five inputs) confusion (all_returns, row-normalised)
      x: predicted
      y:
        reports/plots/confusion_xgboost_paper.csv: actual
      x_label: predicted class
      y_label: true class
  - reports/figures

stages:
  # Runs before every other stage (each depends on its output) and fails on a bad params.yaml
  # or campaign.yaml before DVC removes any stage's outputs. Its output never changes while
  # the inputs are valid and numpy's SIMD dispatch stays (pipeline/stages/check_params.py);
  # raw/dvc.yaml's check_params comes first.
  check_inputs:
    cmd: python -m pipeline.stages.check_params
    deps:
      - pipeline/__init__.py
      - pipeline/core/base/cli.py
      - pipeline/core/base/cpu_dispatch.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/input_checks.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/inputs/recordings.py
      - pipeline/stages/check_params.py
      - reports/checks/params.json
      - recordings/stages.template.yaml
      - ${data.campaign}/campaign.yaml
      - ${data.campaign}/radar
    params:
      - data
      - evaluate
      - generalise.seeds
      - generalise.sites
      - generalise.campaigns
      - simulate.out
    outs:
      - reports/checks/inputs.json:
          cache: false
          # persist: a refused check leaves the tracked record (DVC would delete it first)
          persist: true

  # What each per-recording stage runs with: processed/code/<stage>.json, the sha256 of every
  # module in the import closure of its command (pipeline/core/base/code_digests.py) and the values
  # of the params.yaml keys the template lists under its `meta: params:`. The per-recording
  # stages depend on that one file, not on each module and params.yaml: a short dvc.lock per
  # recording, which DVC parses for every recording before it runs anything, and no
  # params.yaml parse per recording and stage. Any code edit, or a change to one of the
  # parameters below (the union of the template's lists: a test keeps them equal), reruns
  # this (about a second); only the stages whose digest changed rerun after it.
  code_digests:
    cmd: python -m pipeline.stages.code_digests
    deps:
      - pipeline
      - recordings/stages.template.yaml
      - reports/checks/inputs.json
    params:
      - data.campaign
      - gate
      - ingest
      - merge_labels
      - split
      - sync
      - window.length_ms
      - window.points
      - window.seed
      - window.shard_samples
    outs:
      - processed/code

  # ingest -> merge_labels run per recording, in recordings/<recording>/dvc.yaml (written from
  # recordings/stages.template.yaml for each recording of params.yaml data.recordings, which
  # check_inputs compares with the campaign's radar/ folder): adding, changing or removing one
  # recording reruns only its own stages, then the cheap campaign-wide steps here (ingest_logs,
  # sync_offsets, the *_report stages that assemble the folders' manifests and the reports).
  ingest_logs:
    cmd: python -m pipeline.stages.ingest --logs
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/boxes.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/doctor.py
      - pipeline/core/inputs/flightlog.py
      - pipeline/core/inputs/ingest.py
      - pipeline/core/inputs/label_files.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/inputs/radar_mcap.py
      - pipeline/stages/ingest.py
      - reports/checks/inputs.json
      - ${data.campaign}
    params:
      - data
      - ingest
    outs:
      - processed/ingest/poses
      - processed/ingest/inputs
      - processed/ingest/logs.json

  ingest_report:
    cmd: python -m pipeline.stages.ingest --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/boxes.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/doctor.py
      - pipeline/core/inputs/flightlog.py
      - pipeline/core/inputs/ingest.py
      - pipeline/core/inputs/label_files.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/inputs/radar_mcap.py
      - pipeline/stages/ingest.py
      - reports/checks/inputs.json
      - processed/stats/ingest
      - processed/ingest/logs.json
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - ingest
    outs:
      - processed/ingest/points/_manifest.json
      - reports/data/ingest.json:
          cache: false

  sync_offsets:
    cmd: python -m pipeline.stages.sync --offsets
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/labelling/gate.py
      - pipeline/core/labelling/sync.py
      - pipeline/core/labelling/sync_files.py
      - pipeline/stages/sync.py
      - reports/checks/inputs.json
      - processed/ingest/points
      - processed/ingest/poses
      - processed/stats/ingest
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - sync
      - gate
    outs:
      - processed/sync/offsets.json
      - processed/sync/poses

  sync_report:
    cmd: python -m pipeline.stages.sync --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/labelling/gate.py
      - pipeline/core/labelling/sync.py
      - pipeline/core/labelling/sync_files.py
      - pipeline/stages/sync.py
      - reports/checks/inputs.json
      - processed/stats/sync
      - processed/sync/offsets.json
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - sync
      - gate
    outs:
      - processed/sync/points/_manifest.json
      - reports/data/sync.json:
          cache: false

  label_gps_report:
    cmd: python -m pipeline.stages.label_gps --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/labelling/gate.py
      - pipeline/core/labelling/label_gps.py
      - pipeline/stages/label_gps.py
      - reports/checks/inputs.json
      - processed/labels/gps
      - processed/stats/label_gps
      - processed/ingest/logs.json
      - ${data.campaign}/campaign.yaml
    params:
      - data
      - gate
    outs:
      - processed/labels/gps.parquet
      - reports/labels/gps.json:
          cache: false

  label_region_report:
    cmd: python -m pipeline.stages.label_region --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/label_files.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/labelling/label_region.py
      - pipeline/stages/label_region.py
      - reports/checks/inputs.json
      - processed/labels/region
      - processed/stats/label_region
      - ${data.campaign}/campaign.yaml
    params:
      - data
    outs:
      - processed/labels/region.parquet
      - reports/labels/region.json:
          cache: false

  merge_labels_report:
    cmd: python -m pipeline.stages.merge_labels --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/boxes.py
      - pipeline/core/inputs/label_files.py
      - pipeline/core/labelling/label_report.py
      - pipeline/core/labelling/merge_labels.py
      - pipeline/stages/merge_labels.py
      - reports/checks/inputs.json
      - processed/stats/merge_labels
      # not read: they order the other reports before it, so that `dvc repro window` (or
      # any stage after merge_labels) brings every report of the data stages up to date
      - processed/sync/points/_manifest.json
      - processed/labels/gps.parquet
      - processed/labels/region.parquet
      - ${data.campaign}
    params:
      - data
      - merge_labels
    outs:
      - processed/labeled/points/_manifest.json
      - reports/labels/dataset.md:
          cache: false
      - reports/labels/dataset.json:
          cache: false
      - reports/labels/quality.md:
          cache: false
    metrics:
      - reports/labels/quality.json:
          cache: false

  extra_inputs_report:
    cmd: python -m pipeline.stages.extra_inputs --report
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/extra_inputs.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/points.py
      - pipeline/stages/extra_inputs.py
      - reports/checks/inputs.json
      - processed/labeled/points/_manifest.json
      - processed/stats/extra_inputs
    params:
      - window.length_ms
    outs:
      - processed/extra_inputs/_manifest.json
      - reports/data/extra_inputs.json:
          cache: false

  characterise:
    cmd: python -m pipeline.stages.characterise
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/points.py
      - pipeline/core/evaluation/characterise.py
      - pipeline/core/figures/characterise.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/stages/characterise.py
      - reports/checks/inputs.json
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

  # The campaign-wide part of the dataset: each recording's `split` and `pack` ran in
  # recordings/<rec>/dvc.yaml; this checks the split as a whole, oversamples, fits the scale
  # and indexes every recording's shards (pipeline/stages/window.py). It reads the per-recording
  # files; it depends on their stats (which hash them), as the *_report stages do.
  window:
    cmd: python -m pipeline.stages.window
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/extra_inputs.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/oversample.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/points.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/dataset/split.py
      - pipeline/core/dataset/window.py
      - pipeline/core/dataset/windowing.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/stages/window.py
      - reports/checks/inputs.json
      - reports/data/ingest.json
      - processed/labeled/points/_manifest.json
      - processed/stats/split
      - processed/stats/window
      - processed/stats/extra_inputs
      - processed/extra_inputs/_manifest.json
    params:
      - split
      - oversample
      - window
    outs:
      - processed/windows
      - processed/split/_manifest.json
      - reports/data/split.json:
          cache: false
      - reports/data/oversample.json:
          cache: false
      - reports/data/window.json:
          cache: false

  train:
    # train.devices x train.nodes > 1: it re-executes itself under torch.distributed.run
    cmd: python -m pipeline.stages.train
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/metrics.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/learning/augment.py
      - pipeline/core/learning/checkpoint.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/distributed.py
      - pipeline/core/learning/input_ranges.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/core/learning/train.py
      - pipeline/core/learning/train_step.py
      - pipeline/stages/train.py
      - reports/checks/inputs.json
      - processed/windows
      - processed/packed
    params:
      - train
    outs:
      - models/pointnet
    # dvclive writes these (Live(dvcyaml=None): it never edits this file)
    metrics:
      - dvclive/train/metrics.json:
          cache: false
      # train as its preset resolved it (model, features, schedule): a column in dvc exp show
      - reports/train_config.json:
          cache: false
    plots:
      - dvclive/train/plots/metrics:
          x: step
          cache: false

  train_pose_free:
    # the same PointNet on the inputs of train.features that need no host pose:
    # predict falls back to it for a recording without a flight log
    cmd: python -m pipeline.stages.train --pose-free
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/metrics.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/learning/augment.py
      - pipeline/core/learning/checkpoint.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/distributed.py
      - pipeline/core/learning/input_ranges.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/core/learning/train.py
      - pipeline/core/learning/train_step.py
      - pipeline/stages/train.py
      - reports/checks/inputs.json
      - processed/windows
      - processed/packed
    params:
      - train
    outs:
      - models/pointnet_pose_free
    # dvclive writes these (Live(dvcyaml=None): it never edits this file)
    metrics:
      - dvclive/train_pose_free/metrics.json:
          cache: false
    plots:
      - dvclive/train_pose_free/plots/metrics:
          x: step
          cache: false

  train_baselines:
    cmd: python -m pipeline.stages.train_baselines
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/input_ranges.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/core/learning/train_baselines.py
      - pipeline/stages/train_baselines.py
      - reports/checks/inputs.json
      - processed/windows
      - processed/packed
    params:
      - baselines
      - train.preset
      - train.features
    outs:
      - models/random_forest
      - models/xgboost
      - models/random_forest_paper
      - models/xgboost_paper

  # Tracked hazards: tracks.model's predictions on every validation return (the
  # returns evaluate scores), clustered into detections, tracked (EKF), closest approach and
  # alerts; scored as objects against the truth (its digest: processed/ingest/inputs, since a
  # campaign may have no truth folder). evaluate copies reports/tracks/metrics.json into
  # reports/metrics.json `tracks`.
  track:
    cmd: python -m pipeline.stages.track
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/points.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/figures/track.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/core/tracking/cpa.py
      - pipeline/core/tracking/detections.py
      - pipeline/core/tracking/inputs.py
      - pipeline/core/tracking/metrics.py
      - pipeline/core/tracking/obstacle_map.py
      - pipeline/core/tracking/recording.py
      - pipeline/core/tracking/report.py
      - pipeline/core/tracking/tracker.py
      - pipeline/stages/track.py
      - reports/checks/inputs.json
      - models/pointnet
      - models/pointnet_pose_free
      - models/random_forest
      - models/xgboost
      - models/random_forest_paper
      - models/xgboost_paper
      - processed/windows
      - processed/packed
      - processed/labeled/points
      - processed/labels/gps
      - processed/sync/points
      - processed/ingest/inputs
    params:
      - data
      - tracks
    outs:
      - processed/tracks
      - reports/tracks:
          cache: false

  evaluate:
    cmd: python -m pipeline.stages.evaluate
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/metrics.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/points.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/evaluation/evaluate.py
      - pipeline/core/evaluation/report_tables.py
      - pipeline/core/figures/evaluate.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/stages/evaluate.py
      - reports/checks/inputs.json
      - models/pointnet
      - models/pointnet_pose_free
      - models/random_forest
      - models/xgboost
      - models/random_forest_paper
      - models/xgboost_paper
      - processed/windows
      - processed/packed
      - processed/labeled/points
      - reports/labels/dataset.md
      - reports/labels/quality.md
      - reports/generalisation/metrics.json
      - reports/tracks/metrics.json
    params:
      - data.campaign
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
      - reports/pointnet_pose_free:
          cache: false
      - reports/random_forest_paper:
          cache: false
      - reports/xgboost_paper:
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
      # the headline (accuracy, macro F1, mIoU per model, and unseen macro F1): `dvc exp show`
      - reports/headline.json:
          cache: false

  # Unseen flights (docs/GUIDE.md "Unseen flights"): per seed of generalise.seeds, a campaign
  # simulated with that seed and labelled by the unchanged stage modules (--campaign,
  # --out-root); `generalise` scores the trained models on every return of each. Their
  # reports are cached outs: under processed/ git never holds them.
  generalise_simulate:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.generalise_simulate --seed ${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/inputs/radar_mcap.py
        - pipeline/core/simulator/profiles.py
        - pipeline/core/simulator/radar.py
        - pipeline/core/simulator/scenario.py
        - pipeline/core/simulator/simulation.py
        - pipeline/core/simulator/site.py
        - pipeline/core/simulator/writers.py
        - pipeline/stages/generalise_simulate.py
        - reports/checks/inputs.json
      params:
        - simulate.profile
        - simulate.manual_miss_rate
        - simulate.radar_clock_offset_s
        - simulate.target_clock_offset_s
        - simulate.target_log_latency_s
        - simulate.duration_scale
        - simulate.site
        - generalise.duration_scale
      outs:
        - raw/generalise/seed${item}

  generalise_ingest:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.ingest --campaign raw/generalise/seed${item} --out-root processed/generalise/seed${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/doctor.py
        - pipeline/core/inputs/flightlog.py
        - pipeline/core/inputs/ingest.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/inputs/radar_mcap.py
        - pipeline/stages/ingest.py
        - reports/checks/inputs.json
        - raw/generalise/seed${item}
      params:
        - data
        - ingest
      outs:
        - processed/generalise/seed${item}/processed/ingest/points
        - processed/generalise/seed${item}/processed/ingest/poses
        - processed/generalise/seed${item}/reports/data/ingest.json

  generalise_sync:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.sync --campaign raw/generalise/seed${item} --out-root processed/generalise/seed${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/sync.py
        - pipeline/core/labelling/sync_files.py
        - pipeline/stages/sync.py
        - reports/checks/inputs.json
        - processed/generalise/seed${item}/processed/ingest/points
        - processed/generalise/seed${item}/processed/ingest/poses
        - raw/generalise/seed${item}/campaign.yaml
      params:
        - data
        - sync
        - gate
      outs:
        - processed/generalise/seed${item}/processed/sync/points
        - processed/generalise/seed${item}/reports/data/sync.json

  generalise_label_gps:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.label_gps --campaign raw/generalise/seed${item} --out-root processed/generalise/seed${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/label_gps.py
        - pipeline/stages/label_gps.py
        - reports/checks/inputs.json
        - processed/generalise/seed${item}/processed/sync/points
        - processed/generalise/seed${item}/processed/ingest/poses
        - raw/generalise/seed${item}/campaign.yaml
      params:
        - data
        - gate
      outs:
        - processed/generalise/seed${item}/processed/labels/gps.parquet
        - processed/generalise/seed${item}/reports/labels/gps.json

  generalise_label_region:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.label_region --campaign raw/generalise/seed${item} --out-root processed/generalise/seed${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/label_region.py
        - pipeline/stages/label_region.py
        - reports/checks/inputs.json
        - processed/generalise/seed${item}/processed/sync/points
        - raw/generalise/seed${item}
      params:
        - data
      outs:
        - processed/generalise/seed${item}/processed/labels/region.parquet
        - processed/generalise/seed${item}/reports/labels/region.json

  generalise_merge_labels:
    foreach: ${generalise.seeds}
    do:
      cmd: python -m pipeline.stages.merge_labels --campaign raw/generalise/seed${item} --out-root processed/generalise/seed${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/labelling/label_report.py
        - pipeline/core/labelling/merge_labels.py
        - pipeline/stages/merge_labels.py
        - reports/checks/inputs.json
        - processed/generalise/seed${item}/processed/ingest/points
        - processed/generalise/seed${item}/processed/sync/points
        - processed/generalise/seed${item}/processed/labels/gps.parquet
        - processed/generalise/seed${item}/processed/labels/region.parquet
        - raw/generalise/seed${item}
      params:
        - data
        - merge_labels
      outs:
        - processed/generalise/seed${item}/processed/labeled/points
        - processed/generalise/seed${item}/reports/labels/dataset.md
        - processed/generalise/seed${item}/reports/labels/dataset.json
        - processed/generalise/seed${item}/reports/labels/quality.md
        - processed/generalise/seed${item}/reports/labels/quality.json

  # Other airfields (protocol `unseen_site`, docs/GUIDE.md): per site of generalise.sites,
  # a campaign simulated at that site with new flights, labelled by the same chain.
  generalise_site_simulate:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.generalise_simulate --site ${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/inputs/radar_mcap.py
        - pipeline/core/simulator/profiles.py
        - pipeline/core/simulator/radar.py
        - pipeline/core/simulator/scenario.py
        - pipeline/core/simulator/simulation.py
        - pipeline/core/simulator/site.py
        - pipeline/core/simulator/writers.py
        - pipeline/stages/generalise_simulate.py
        - reports/checks/inputs.json
      params:
        - simulate.profile
        - simulate.manual_miss_rate
        - simulate.radar_clock_offset_s
        - simulate.target_clock_offset_s
        - simulate.target_log_latency_s
        - simulate.duration_scale
        - generalise.duration_scale
      outs:
        - raw/generalise/site${item}

  generalise_site_ingest:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.ingest --campaign raw/generalise/site${item} --out-root processed/generalise/site${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/doctor.py
        - pipeline/core/inputs/flightlog.py
        - pipeline/core/inputs/ingest.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/inputs/radar_mcap.py
        - pipeline/stages/ingest.py
        - reports/checks/inputs.json
        - raw/generalise/site${item}
      params:
        - data
        - ingest
      outs:
        - processed/generalise/site${item}/processed/ingest/points
        - processed/generalise/site${item}/processed/ingest/poses
        - processed/generalise/site${item}/reports/data/ingest.json

  generalise_site_sync:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.sync --campaign raw/generalise/site${item} --out-root processed/generalise/site${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/sync.py
        - pipeline/core/labelling/sync_files.py
        - pipeline/stages/sync.py
        - reports/checks/inputs.json
        - processed/generalise/site${item}/processed/ingest/points
        - processed/generalise/site${item}/processed/ingest/poses
        - raw/generalise/site${item}/campaign.yaml
      params:
        - data
        - sync
        - gate
      outs:
        - processed/generalise/site${item}/processed/sync/points
        - processed/generalise/site${item}/reports/data/sync.json

  generalise_site_label_gps:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.label_gps --campaign raw/generalise/site${item} --out-root processed/generalise/site${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/label_gps.py
        - pipeline/stages/label_gps.py
        - reports/checks/inputs.json
        - processed/generalise/site${item}/processed/sync/points
        - processed/generalise/site${item}/processed/ingest/poses
        - raw/generalise/site${item}/campaign.yaml
      params:
        - data
        - gate
      outs:
        - processed/generalise/site${item}/processed/labels/gps.parquet
        - processed/generalise/site${item}/reports/labels/gps.json

  generalise_site_label_region:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.label_region --campaign raw/generalise/site${item} --out-root processed/generalise/site${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/label_region.py
        - pipeline/stages/label_region.py
        - reports/checks/inputs.json
        - processed/generalise/site${item}/processed/sync/points
        - raw/generalise/site${item}
      params:
        - data
      outs:
        - processed/generalise/site${item}/processed/labels/region.parquet
        - processed/generalise/site${item}/reports/labels/region.json

  generalise_site_merge_labels:
    foreach: ${generalise.sites}
    do:
      cmd: python -m pipeline.stages.merge_labels --campaign raw/generalise/site${item} --out-root processed/generalise/site${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/labelling/label_report.py
        - pipeline/core/labelling/merge_labels.py
        - pipeline/stages/merge_labels.py
        - reports/checks/inputs.json
        - processed/generalise/site${item}/processed/ingest/points
        - processed/generalise/site${item}/processed/sync/points
        - processed/generalise/site${item}/processed/labels/gps.parquet
        - processed/generalise/site${item}/processed/labels/region.parquet
        - raw/generalise/site${item}
      params:
        - data
        - merge_labels
      outs:
        - processed/generalise/site${item}/processed/labeled/points
        - processed/generalise/site${item}/reports/labels/dataset.md
        - processed/generalise/site${item}/reports/labels/dataset.json
        - processed/generalise/site${item}/reports/labels/quality.md
        - processed/generalise/site${item}/reports/labels/quality.json

  # The user's own unseen campaigns (generalise.campaigns, e.g. raw/other-day): the same
  # labelling chain, each under processed/generalise/<campaign>, scored by generalise
  # against its own labels.
  generalise_campaign_ingest:
    foreach: ${generalise.campaigns}
    do:
      cmd: python -m pipeline.stages.ingest --campaign ${item} --out-root processed/generalise/${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/doctor.py
        - pipeline/core/inputs/flightlog.py
        - pipeline/core/inputs/ingest.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/inputs/radar_mcap.py
        - pipeline/stages/ingest.py
        - reports/checks/inputs.json
        - ${item}
      params:
        - data
        - ingest
      outs:
        - processed/generalise/${item}/processed/ingest/points
        - processed/generalise/${item}/processed/ingest/poses
        - processed/generalise/${item}/reports/data/ingest.json

  generalise_campaign_sync:
    foreach: ${generalise.campaigns}
    do:
      cmd: python -m pipeline.stages.sync --campaign ${item} --out-root processed/generalise/${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/progress.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/sync.py
        - pipeline/core/labelling/sync_files.py
        - pipeline/stages/sync.py
        - reports/checks/inputs.json
        - processed/generalise/${item}/processed/ingest/points
        - processed/generalise/${item}/processed/ingest/poses
        - ${item}/campaign.yaml
      params:
        - data
        - sync
        - gate
      outs:
        - processed/generalise/${item}/processed/sync/points
        - processed/generalise/${item}/reports/data/sync.json

  generalise_campaign_label_gps:
    foreach: ${generalise.campaigns}
    do:
      cmd: python -m pipeline.stages.label_gps --campaign ${item} --out-root processed/generalise/${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/gate.py
        - pipeline/core/labelling/label_gps.py
        - pipeline/stages/label_gps.py
        - reports/checks/inputs.json
        - processed/generalise/${item}/processed/sync/points
        - processed/generalise/${item}/processed/ingest/poses
        - ${item}/campaign.yaml
      params:
        - data
        - gate
      outs:
        - processed/generalise/${item}/processed/labels/gps.parquet
        - processed/generalise/${item}/reports/labels/gps.json

  generalise_campaign_label_region:
    foreach: ${generalise.campaigns}
    do:
      cmd: python -m pipeline.stages.label_region --campaign ${item} --out-root processed/generalise/${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/geo.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/campaign.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/inputs/radar_layouts.py
        - pipeline/core/labelling/label_region.py
        - pipeline/stages/label_region.py
        - reports/checks/inputs.json
        - processed/generalise/${item}/processed/sync/points
        - ${item}
      params:
        - data
      outs:
        - processed/generalise/${item}/processed/labels/region.parquet
        - processed/generalise/${item}/reports/labels/region.json

  generalise_campaign_merge_labels:
    foreach: ${generalise.campaigns}
    do:
      cmd: python -m pipeline.stages.merge_labels --campaign ${item} --out-root processed/generalise/${item}
      deps:
        - pipeline/core/base/cli.py
        - pipeline/core/base/feature_names.py
        - pipeline/core/base/files.py
        - pipeline/core/base/names.py
        - pipeline/core/base/params.py
        - pipeline/core/base/paths.py
        - pipeline/core/base/registry.py
        - pipeline/core/base/schema.py
        - pipeline/core/base/yaml_safe.py
        - pipeline/core/inputs/boxes.py
        - pipeline/core/inputs/label_files.py
        - pipeline/core/labelling/label_report.py
        - pipeline/core/labelling/merge_labels.py
        - pipeline/stages/merge_labels.py
        - reports/checks/inputs.json
        - processed/generalise/${item}/processed/ingest/points
        - processed/generalise/${item}/processed/sync/points
        - processed/generalise/${item}/processed/labels/gps.parquet
        - processed/generalise/${item}/processed/labels/region.parquet
        - ${item}
      params:
        - data
        - merge_labels
      outs:
        - processed/generalise/${item}/processed/labeled/points
        - processed/generalise/${item}/reports/labels/dataset.md
        - processed/generalise/${item}/reports/labels/dataset.json
        - processed/generalise/${item}/reports/labels/quality.md
        - processed/generalise/${item}/reports/labels/quality.json

  generalise:
    cmd: python -m pipeline.stages.generalise
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/metrics.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/dataset/extra_inputs.py
      - pipeline/core/dataset/features.py
      - pipeline/core/dataset/packing.py
      - pipeline/core/dataset/points.py
      - pipeline/core/dataset/samples.py
      - pipeline/core/dataset/shards.py
      - pipeline/core/evaluation/evaluate.py
      - pipeline/core/evaluation/generalise.py
      - pipeline/core/evaluation/report_tables.py
      - pipeline/core/figures/evaluate.py
      - pipeline/core/learning/deploy.py
      - pipeline/core/learning/inference.py
      - pipeline/core/learning/model.py
      - pipeline/core/learning/model_io.py
      - pipeline/core/learning/runtime.py
      - pipeline/stages/generalise.py
      - reports/checks/inputs.json
      - models/pointnet
      - models/pointnet_pose_free
      - models/random_forest
      - models/xgboost
      - models/random_forest_paper
      - models/xgboost_paper
      - processed/windows/meta.json
      - processed/windows/extra_meta.json
      - processed/generalise
    params:
      - generalise
      - simulate.profile
      - simulate.duration_scale
    outs:
      - reports/generalisation:
          cache: false

  # What a model could learn without learning radar (pipeline/core/evaluation/shortcuts.py):
  # per class the distribution of each input, each input's AUC alone for infrastructure
  # against ground, and a nearest-neighbour memoriser of the training campaign's labelled
  # positions scored on each unseen campaign of `generalise`.
  shortcuts:
    cmd: python -m pipeline.stages.shortcuts
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/evaluation/shortcuts.py
      - pipeline/stages/shortcuts.py
      - reports/checks/inputs.json
      - processed/labeled/points
      - processed/extra_inputs/_manifest.json
      - processed/generalise
    params:
      - data.recordings
      - generalise.seeds
      - generalise.sites
    outs:
      - reports/data/shortcuts.md:
          cache: false
      - reports/data/shortcuts.json:
          cache: false
