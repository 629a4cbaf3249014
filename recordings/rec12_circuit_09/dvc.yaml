# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec12_circuit_09
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec12_circuit_09.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec12_circuit_09.parquet
      - processed/stats/ingest/rec12_circuit_09.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec12_circuit_09
      - python -m pipeline.stages.label_gps --recording rec12_circuit_09
      - python -m pipeline.stages.label_region --recording rec12_circuit_09
      - python -m pipeline.stages.merge_labels --recording rec12_circuit_09
      - python -m pipeline.stages.extra_inputs --recording rec12_circuit_09
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec12_circuit_09.parquet
      - processed/ingest/inputs/rec12_circuit_09.json
      - processed/sync/poses/rec12_circuit_09.parquet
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
      - processed/sync/points/rec12_circuit_09.parquet
      - processed/stats/sync/rec12_circuit_09.json
      - processed/labels/gps/rec12_circuit_09.parquet
      - processed/stats/label_gps/rec12_circuit_09.json
      - processed/labels/region/rec12_circuit_09.parquet
      - processed/stats/label_region/rec12_circuit_09.json
      - processed/labeled/points/rec12_circuit_09.parquet
      - processed/stats/merge_labels/rec12_circuit_09.json
      - processed/extra_inputs/rec12_circuit_09.parquet
      - processed/stats/extra_inputs/rec12_circuit_09.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec12_circuit_09
      - python -m pipeline.stages.pack --recording rec12_circuit_09
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec12_circuit_09.parquet
      - processed/extra_inputs/rec12_circuit_09.parquet
      - processed/stats/extra_inputs/rec12_circuit_09.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec12_circuit_09.parquet
      - processed/stats/split/rec12_circuit_09.json
      - processed/packed/rec12_circuit_09
      - processed/stats/window/rec12_circuit_09.json
