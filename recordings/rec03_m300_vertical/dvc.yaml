# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec03_m300_vertical
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec03_m300_vertical.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec03_m300_vertical.parquet
      - processed/stats/ingest/rec03_m300_vertical.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec03_m300_vertical
      - python -m pipeline.stages.label_gps --recording rec03_m300_vertical
      - python -m pipeline.stages.label_region --recording rec03_m300_vertical
      - python -m pipeline.stages.merge_labels --recording rec03_m300_vertical
      - python -m pipeline.stages.extra_inputs --recording rec03_m300_vertical
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec03_m300_vertical.parquet
      - processed/ingest/inputs/rec03_m300_vertical.json
      - processed/sync/poses/rec03_m300_vertical.parquet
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
      - processed/sync/points/rec03_m300_vertical.parquet
      - processed/stats/sync/rec03_m300_vertical.json
      - processed/labels/gps/rec03_m300_vertical.parquet
      - processed/stats/label_gps/rec03_m300_vertical.json
      - processed/labels/region/rec03_m300_vertical.parquet
      - processed/stats/label_region/rec03_m300_vertical.json
      - processed/labeled/points/rec03_m300_vertical.parquet
      - processed/stats/merge_labels/rec03_m300_vertical.json
      - processed/extra_inputs/rec03_m300_vertical.parquet
      - processed/stats/extra_inputs/rec03_m300_vertical.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec03_m300_vertical
      - python -m pipeline.stages.pack --recording rec03_m300_vertical
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec03_m300_vertical.parquet
      - processed/extra_inputs/rec03_m300_vertical.parquet
      - processed/stats/extra_inputs/rec03_m300_vertical.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec03_m300_vertical.parquet
      - processed/stats/split/rec03_m300_vertical.json
      - processed/packed/rec03_m300_vertical
      - processed/stats/window/rec03_m300_vertical.json
