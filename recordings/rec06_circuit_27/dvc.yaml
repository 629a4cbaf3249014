# Written by `python -m pipeline.tools.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.stages.ingest --recording rec06_circuit_27
    deps:
      - processed/code/ingest.json
      - reports/checks/inputs.json
      - raw/simulated/campaign.yaml
      - raw/simulated/radar/rec06_circuit_27.mcap
    meta:
      params:
        - data.campaign
        - ingest
    outs:
      - processed/ingest/points/rec06_circuit_27.parquet
      - processed/stats/ingest/rec06_circuit_27.json

  # After the campaign-wide sync_offsets (the poses cut to this recording's span).
  label:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.sync --recording rec06_circuit_27
      - python -m pipeline.stages.label_gps --recording rec06_circuit_27
      - python -m pipeline.stages.label_region --recording rec06_circuit_27
      - python -m pipeline.stages.merge_labels --recording rec06_circuit_27
      - python -m pipeline.stages.extra_inputs --recording rec06_circuit_27
    deps:
      - processed/code/label.json
      - reports/checks/inputs.json
      - processed/ingest/points/rec06_circuit_27.parquet
      - processed/ingest/inputs/rec06_circuit_27.json
      - processed/sync/poses/rec06_circuit_27.parquet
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
      - processed/sync/points/rec06_circuit_27.parquet
      - processed/stats/sync/rec06_circuit_27.json
      - processed/labels/gps/rec06_circuit_27.parquet
      - processed/stats/label_gps/rec06_circuit_27.json
      - processed/labels/region/rec06_circuit_27.parquet
      - processed/stats/label_region/rec06_circuit_27.json
      - processed/labeled/points/rec06_circuit_27.parquet
      - processed/stats/merge_labels/rec06_circuit_27.json
      - processed/extra_inputs/rec06_circuit_27.parquet
      - processed/stats/extra_inputs/rec06_circuit_27.json

  pack:
    wdir: ../..
    cmd:
      - python -m pipeline.stages.split --recording rec06_circuit_27
      - python -m pipeline.stages.pack --recording rec06_circuit_27
    deps:
      - processed/code/pack.json
      - reports/checks/inputs.json
      - processed/labeled/points/rec06_circuit_27.parquet
      - processed/extra_inputs/rec06_circuit_27.parquet
      - processed/stats/extra_inputs/rec06_circuit_27.json
    meta:
      params:
        - split
        - window.length_ms
        - window.points
        - window.seed
        - window.shard_samples
    outs:
      - processed/split/rec06_circuit_27.parquet
      - processed/stats/split/rec06_circuit_27.json
      - processed/packed/rec06_circuit_27
      - processed/stats/window/rec06_circuit_27.json
