# Written by `python -m pipeline.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
vars:
  - recording: "rec04_mini_manual"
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

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.sync --recording ${recording}
      - python -m pipeline.label_gps --recording ${recording}
      - python -m pipeline.label_region --recording ${recording}
      - python -m pipeline.merge_labels --recording ${recording}
      - python -m pipeline.extra_inputs --recording ${recording}
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - processed/sync/poses/${recording}.parquet
      - processed/sync/offsets.json
      - raw/simulated/campaign.yaml
    params:
      - data.campaign
      - sync
      - gate
      - merge_labels
      - window.length_ms
    outs:
      - processed/sync/points/${recording}.parquet
      - processed/stats/sync/${recording}.json
      - processed/labels/gps/${recording}.parquet
      - processed/stats/label_gps/${recording}.json
      - processed/labels/region/${recording}.parquet
      - processed/stats/label_region/${recording}.json
      - processed/labeled/points/${recording}.parquet
      - processed/stats/merge_labels/${recording}.json
      - processed/extra_inputs/${recording}.parquet
      - processed/stats/extra_inputs/${recording}.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.split --recording ${recording}
      - python -m pipeline.pack --recording ${recording}
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/${recording}.parquet
      - processed/extra_inputs/${recording}.parquet
      - processed/stats/extra_inputs/${recording}.json
    params:
      - split
      - window.length_ms
      - window.points
      - window.seed
      - window.shard_samples
    outs:
      - processed/split/${recording}.parquet
      - processed/stats/split/${recording}.json
      - processed/packed/${recording}
      - processed/stats/window/${recording}.json
