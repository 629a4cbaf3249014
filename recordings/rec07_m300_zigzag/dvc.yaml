# Written by `python -m pipeline.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
vars:
  - recording: "rec07_m300_zigzag"
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.ingest --recording ${recording}
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/${recording}.mcap
    params:
      - data.campaign
      - ingest
    outs:
      - processed/ingest/points/${recording}.parquet
      - processed/stats/ingest/${recording}.json

  sync:
    wdir: ../..
    cmd: python -m pipeline.sync --recording ${recording}
    deps:
      - processed/code/sync.json
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/sync/poses/${recording}.parquet
      - processed/sync/offsets.json
      - raw/simulated/campaign.yaml
    params:
      - data.campaign
      - sync
      - gate
    outs:
      - processed/sync/points/${recording}.parquet
      - processed/stats/sync/${recording}.json

  label_gps:
    wdir: ../..
    cmd: python -m pipeline.label_gps --recording ${recording}
    deps:
      - processed/code/label_gps.json
      - reports/checks/inputs.json
      - processed/sync/points/${recording}.parquet
      - raw/simulated/campaign.yaml
    params:
      - data.campaign
      - gate
    outs:
      - processed/labels/gps/${recording}.parquet
      - processed/stats/label_gps/${recording}.json

  label_region:
    wdir: ../..
    cmd: python -m pipeline.label_region --recording ${recording}
    deps:
      - processed/code/label_region.json
      - reports/checks/inputs.json
      - processed/sync/points/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - raw/simulated/campaign.yaml
    params:
      - data.campaign
    outs:
      - processed/labels/region/${recording}.parquet
      - processed/stats/label_region/${recording}.json

  merge_labels:
    wdir: ../..
    cmd: python -m pipeline.merge_labels --recording ${recording}
    deps:
      - processed/code/merge_labels.json
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/sync/points/${recording}.parquet
      - processed/labels/gps/${recording}.parquet
      - processed/labels/region/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - raw/simulated/campaign.yaml
    params:
      - data.campaign
      - merge_labels
    outs:
      - processed/labeled/points/${recording}.parquet
      - processed/stats/merge_labels/${recording}.json

  extra_inputs:
    wdir: ../..
    cmd: python -m pipeline.extra_inputs --recording ${recording}
    deps:
      - processed/code/extra_inputs.json
      - reports/checks/inputs.json
      - processed/labeled/points/${recording}.parquet
      - processed/sync/points/${recording}.parquet
    params:
      - window.length_ms
    outs:
      - processed/extra_inputs/${recording}.parquet
      - processed/stats/extra_inputs/${recording}.json

  split:
    wdir: ../..
    cmd: python -m pipeline.split --recording ${recording}
    deps:
      - processed/code/split.json
      - reports/checks/inputs.json
      - processed/labeled/points/${recording}.parquet
    params:
      - split
      - window.length_ms
    outs:
      - processed/split/${recording}.parquet
      - processed/stats/split/${recording}.json

  pack:
    wdir: ../..
    cmd: python -m pipeline.pack --recording ${recording}
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/${recording}.parquet
      - processed/extra_inputs/${recording}.parquet
      - processed/stats/extra_inputs/${recording}.json
      - processed/split/${recording}.parquet
    params:
      - window.length_ms
      - window.points
      - window.seed
      - window.shard_samples
    outs:
      - processed/packed/${recording}
      - processed/stats/window/${recording}.json
