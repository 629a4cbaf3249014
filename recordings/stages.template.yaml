# The per-recording stages (DESIGN.md "Per-recording stages"), three per recording: `ingest`
# (its MCAP), `label` (sync -> label_gps, label_region -> merge_labels -> extra_inputs, one
# command each) and `pack` (split -> pack). `python -m pipeline.tools.recordings --write` writes
# recordings/<recording>/dvc.yaml from this file for every recording of params.yaml's
# `data.recordings`, with ${recording} and ${data.campaign} written out (the recording's
# name, params.yaml's campaign folder): no `vars:` for DVC to read and fill in per recording,
# and check_inputs refuses files written for another campaign. Each recording has its own
# dvc.yaml and dvc.lock: adding one adds its stages and leaves every other file alone, and
# DVC rewrites only that small lock after each stage. What a stage runs with, its code and
# its parameters, is its processed/code/<stage>.json (stage code_digests: the sha256 of each
# module its commands import, and the values of the params.yaml keys under its `meta:
# params:`, which DVC itself ignores): a `params:` list here would make DVC parse params.yaml
# once per recording and stage at every `dvc status` and `dvc repro`. The commands of one
# recording are grouped into few stages: DVC parses every recording's lock and checks every
# stage before and while it runs one new recording, so a campaign of a hundred recordings
# pays for every stage and every line. Edit this file, then rerun that command.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording ${recording}
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - ${data.campaign}/campaign.yaml
      - ${data.campaign}/radar/${recording}.mcap
    meta:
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
      - python -m pipeline.stages.sync --recording ${recording}
      - python -m pipeline.stages.label_gps --recording ${recording}
      - python -m pipeline.stages.label_region --recording ${recording}
      - python -m pipeline.stages.merge_labels --recording ${recording}
      - python -m pipeline.stages.extra_inputs --recording ${recording}
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - processed/sync/poses/${recording}.parquet
      - processed/sync/offsets.json
      - ${data.campaign}/campaign.yaml
    meta:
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
      - python -m pipeline.stages.split --recording ${recording}
      - python -m pipeline.stages.pack --recording ${recording}
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/${recording}.parquet
      - processed/extra_inputs/${recording}.parquet
      - processed/stats/extra_inputs/${recording}.json
    meta:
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
