# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec07_m300_zigzag
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec07_m300_zigzag.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec07_m300_zigzag.parquet
      - processed/stats/ingest/rec07_m300_zigzag.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec07_m300_zigzag
      - python -m pipeline.stages.label_gps --recording rec07_m300_zigzag
      - python -m pipeline.stages.label_region --recording rec07_m300_zigzag
      - python -m pipeline.stages.merge_labels --recording rec07_m300_zigzag
      - python -m pipeline.stages.extra_inputs --recording rec07_m300_zigzag
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec07_m300_zigzag.parquet
      - processed/ingest/inputs/rec07_m300_zigzag.json
      - processed/sync/poses/rec07_m300_zigzag.parquet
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
      - processed/sync/points/rec07_m300_zigzag.parquet
      - processed/stats/sync/rec07_m300_zigzag.json
      - processed/labels/gps/rec07_m300_zigzag.parquet
      - processed/stats/label_gps/rec07_m300_zigzag.json
      - processed/labels/region/rec07_m300_zigzag.parquet
      - processed/stats/label_region/rec07_m300_zigzag.json
      - processed/labeled/points/rec07_m300_zigzag.parquet
      - processed/stats/merge_labels/rec07_m300_zigzag.json
      - processed/extra_inputs/rec07_m300_zigzag.parquet
      - processed/stats/extra_inputs/rec07_m300_zigzag.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec07_m300_zigzag
      - python -m pipeline.stages.pack --recording rec07_m300_zigzag
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec07_m300_zigzag.parquet
      - processed/extra_inputs/rec07_m300_zigzag.parquet
      - processed/stats/extra_inputs/rec07_m300_zigzag.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec07_m300_zigzag.parquet
      - processed/stats/split/rec07_m300_zigzag.json
      - processed/packed/rec07_m300_zigzag
      - processed/stats/window/rec07_m300_zigzag.json
