# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec09_mini_buildings
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec09_mini_buildings.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec09_mini_buildings.parquet
      - processed/stats/ingest/rec09_mini_buildings.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec09_mini_buildings
      - python -m pipeline.stages.label_gps --recording rec09_mini_buildings
      - python -m pipeline.stages.label_region --recording rec09_mini_buildings
      - python -m pipeline.stages.merge_labels --recording rec09_mini_buildings
      - python -m pipeline.stages.extra_inputs --recording rec09_mini_buildings
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec09_mini_buildings.parquet
      - processed/ingest/inputs/rec09_mini_buildings.json
      - processed/sync/poses/rec09_mini_buildings.parquet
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
      - processed/sync/points/rec09_mini_buildings.parquet
      - processed/stats/sync/rec09_mini_buildings.json
      - processed/labels/gps/rec09_mini_buildings.parquet
      - processed/stats/label_gps/rec09_mini_buildings.json
      - processed/labels/region/rec09_mini_buildings.parquet
      - processed/stats/label_region/rec09_mini_buildings.json
      - processed/labeled/points/rec09_mini_buildings.parquet
      - processed/stats/merge_labels/rec09_mini_buildings.json
      - processed/extra_inputs/rec09_mini_buildings.parquet
      - processed/stats/extra_inputs/rec09_mini_buildings.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec09_mini_buildings
      - python -m pipeline.stages.pack --recording rec09_mini_buildings
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec09_mini_buildings.parquet
      - processed/extra_inputs/rec09_mini_buildings.parquet
      - processed/stats/extra_inputs/rec09_mini_buildings.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec09_mini_buildings.parquet
      - processed/stats/split/rec09_mini_buildings.json
      - processed/packed/rec09_mini_buildings
      - processed/stats/window/rec09_mini_buildings.json
