# The simulator lives in its own dvc.yaml so that a root `dvc repro` runs it only when
# `data.campaign` is its output (the default). With a real campaign (`dvc add raw/<name>`)
# nothing upstream of `ingest` is the simulator, and it never runs.
stages:
  # Validates the whole params.yaml (every section, unknown ones included) before any stage
  # runs: every stage depends on its output, directly or through check_inputs (dvc.yaml).
  check_params:
    wdir: ..
    cmd: python -m pipeline.check_params --no-campaign
    deps:
      - pipeline/__init__.py
      - pipeline/check_params.py
      - pipeline/core/campaign.py
      - pipeline/core/checks.py
      - pipeline/core/cli.py
      - pipeline/core/cpu_dispatch.py
      - pipeline/core/features.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/recordings.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
    params:
      - params.yaml:
    outs:
      - reports/checks/params.json:
          cache: false
          # persist: a refused check leaves the tracked record (DVC would delete it first)
          persist: true

  simulate:
    wdir: ..
    cmd: python -m pipeline.simulate
    deps:
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/progress.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/radar_mcap.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/simulate.py
      - pipeline/core/simulator
      - reports/checks/params.json
    params:
      - simulate
    outs:
      - raw/simulated
