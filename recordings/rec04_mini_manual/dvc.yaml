# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec04_mini_manual
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec04_mini_manual.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec04_mini_manual.parquet
      - processed/stats/ingest/rec04_mini_manual.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec04_mini_manual
      - python -m pipeline.stages.label_gps --recording rec04_mini_manual
      - python -m pipeline.stages.label_region --recording rec04_mini_manual
      - python -m pipeline.stages.merge_labels --recording rec04_mini_manual
      - python -m pipeline.stages.extra_inputs --recording rec04_mini_manual
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec04_mini_manual.parquet
      - processed/ingest/inputs/rec04_mini_manual.json
      - processed/sync/poses/rec04_mini_manual.parquet
      - processed/sync/offsets.json
      - raw/simulated/campaign.yaml
    meta:
      params:
        - data.campaign
        - sync
        - gate
        - merge_labels
        - window.length_ms
    outs:
      - processed/sync/points/rec04_mini_manual.parquet
      - processed/stats/sync/rec04_mini_manual.json
      - processed/labels/gps/rec04_mini_manual.parquet
      - processed/stats/label_gps/rec04_mini_manual.json
      - processed/labels/region/rec04_mini_manual.parquet
      - processed/stats/label_region/rec04_mini_manual.json
      - processed/labeled/points/rec04_mini_manual.parquet
      - processed/stats/merge_labels/rec04_mini_manual.json
      - processed/extra_inputs/rec04_mini_manual.parquet
      - processed/stats/extra_inputs/rec04_mini_manual.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec04_mini_manual
      - python -m pipeline.stages.pack --recording rec04_mini_manual
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec04_mini_manual.parquet
      - processed/extra_inputs/rec04_mini_manual.parquet
      - processed/stats/extra_inputs/rec04_mini_manual.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec04_mini_manual.parquet
      - processed/stats/split/rec04_mini_manual.json
      - processed/packed/rec04_mini_manual
      - processed/stats/window/rec04_mini_manual.json
