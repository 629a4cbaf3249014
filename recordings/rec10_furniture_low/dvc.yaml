# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec10_furniture_low
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec10_furniture_low.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec10_furniture_low.parquet
      - processed/stats/ingest/rec10_furniture_low.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec10_furniture_low
      - python -m pipeline.stages.label_gps --recording rec10_furniture_low
      - python -m pipeline.stages.label_region --recording rec10_furniture_low
      - python -m pipeline.stages.merge_labels --recording rec10_furniture_low
      - python -m pipeline.stages.extra_inputs --recording rec10_furniture_low
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec10_furniture_low.parquet
      - processed/ingest/inputs/rec10_furniture_low.json
      - processed/sync/poses/rec10_furniture_low.parquet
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
      - processed/sync/points/rec10_furniture_low.parquet
      - processed/stats/sync/rec10_furniture_low.json
      - processed/labels/gps/rec10_furniture_low.parquet
      - processed/stats/label_gps/rec10_furniture_low.json
      - processed/labels/region/rec10_furniture_low.parquet
      - processed/stats/label_region/rec10_furniture_low.json
      - processed/labeled/points/rec10_furniture_low.parquet
      - processed/stats/merge_labels/rec10_furniture_low.json
      - processed/extra_inputs/rec10_furniture_low.parquet
      - processed/stats/extra_inputs/rec10_furniture_low.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec10_furniture_low
      - python -m pipeline.stages.pack --recording rec10_furniture_low
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec10_furniture_low.parquet
      - processed/extra_inputs/rec10_furniture_low.parquet
      - processed/stats/extra_inputs/rec10_furniture_low.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec10_furniture_low.parquet
      - processed/stats/split/rec10_furniture_low.json
      - processed/packed/rec10_furniture_low
      - processed/stats/window/rec10_furniture_low.json
