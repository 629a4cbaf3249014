# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec08_mixed
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec08_mixed.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec08_mixed.parquet
      - processed/stats/ingest/rec08_mixed.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec08_mixed
      - python -m pipeline.stages.label_gps --recording rec08_mixed
      - python -m pipeline.stages.label_region --recording rec08_mixed
      - python -m pipeline.stages.merge_labels --recording rec08_mixed
      - python -m pipeline.stages.extra_inputs --recording rec08_mixed
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec08_mixed.parquet
      - processed/ingest/inputs/rec08_mixed.json
      - processed/sync/poses/rec08_mixed.parquet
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
      - processed/sync/points/rec08_mixed.parquet
      - processed/stats/sync/rec08_mixed.json
      - processed/labels/gps/rec08_mixed.parquet
      - processed/stats/label_gps/rec08_mixed.json
      - processed/labels/region/rec08_mixed.parquet
      - processed/stats/label_region/rec08_mixed.json
      - processed/labeled/points/rec08_mixed.parquet
      - processed/stats/merge_labels/rec08_mixed.json
      - processed/extra_inputs/rec08_mixed.parquet
      - processed/stats/extra_inputs/rec08_mixed.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec08_mixed
      - python -m pipeline.stages.pack --recording rec08_mixed
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec08_mixed.parquet
      - processed/extra_inputs/rec08_mixed.parquet
      - processed/stats/extra_inputs/rec08_mixed.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec08_mixed.parquet
      - processed/stats/split/rec08_mixed.json
      - processed/packed/rec08_mixed
      - processed/stats/window/rec08_mixed.json
