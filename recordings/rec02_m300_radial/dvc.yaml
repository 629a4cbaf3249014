# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec02_m300_radial
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec02_m300_radial.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec02_m300_radial.parquet
      - processed/stats/ingest/rec02_m300_radial.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec02_m300_radial
      - python -m pipeline.stages.label_gps --recording rec02_m300_radial
      - python -m pipeline.stages.label_region --recording rec02_m300_radial
      - python -m pipeline.stages.merge_labels --recording rec02_m300_radial
      - python -m pipeline.stages.extra_inputs --recording rec02_m300_radial
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec02_m300_radial.parquet
      - processed/ingest/inputs/rec02_m300_radial.json
      - processed/sync/poses/rec02_m300_radial.parquet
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
      - processed/sync/points/rec02_m300_radial.parquet
      - processed/stats/sync/rec02_m300_radial.json
      - processed/labels/gps/rec02_m300_radial.parquet
      - processed/stats/label_gps/rec02_m300_radial.json
      - processed/labels/region/rec02_m300_radial.parquet
      - processed/stats/label_region/rec02_m300_radial.json
      - processed/labeled/points/rec02_m300_radial.parquet
      - processed/stats/merge_labels/rec02_m300_radial.json
      - processed/extra_inputs/rec02_m300_radial.parquet
      - processed/stats/extra_inputs/rec02_m300_radial.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec02_m300_radial
      - python -m pipeline.stages.pack --recording rec02_m300_radial
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec02_m300_radial.parquet
      - processed/extra_inputs/rec02_m300_radial.parquet
      - processed/stats/extra_inputs/rec02_m300_radial.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec02_m300_radial.parquet
      - processed/stats/split/rec02_m300_radial.json
      - processed/packed/rec02_m300_radial
      - processed/stats/window/rec02_m300_radial.json
