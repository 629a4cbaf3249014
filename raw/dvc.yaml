# The simulator lives in its own dvc.yaml so that a root `dvc repro` runs it only when
# `data.campaign` is its output (the default). With a real campaign (`dvc add raw/<name>`)
# nothing upstream of `ingest` is the simulator, and it never runs.
stages:
  simulate:
    wdir: ..
    cmd: python -m pipeline.simulate
    deps:
      - pipeline/core/cli.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/radar_mcap.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/simulate.py
      - pipeline/core/simulator
    params:
      - simulate
    outs:
      - raw/simulated
