# The simulator lives in its own dvc.yaml so that a root `dvc repro` runs it only when
# `data.campaign` is its output (the default). With a real campaign (`dvc add raw/<name>`)
# nothing upstream of `ingest` is the simulator, and it never runs.
stages:
  simulate:
    wdir: ..
    cmd: python -m pipeline.simulate
    deps:
      - pipeline/simulate
      - pipeline/geo.py
      - pipeline/radar_mcap.py
      - pipeline/schema.py
      - pipeline/params.py
    params:
      - simulate
    outs:
      - raw/simulated
