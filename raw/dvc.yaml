# The simulator lives in its own dvc.yaml so that a root `dvc repro` runs it only when
# `data.campaign` is its output (the default). With a real campaign (`dvc add raw/<name>`)
# nothing upstream of `ingest` is the simulator, and it never runs.
stages:
  # Validates the whole params.yaml (every section, unknown ones included) before any stage
  # runs: every stage depends on its output, directly or through check_inputs (dvc.yaml).
  check_params:
    wdir: ..
    cmd: python -m pipeline.stages.check_params --no-campaign
    deps:
      - pipeline/__init__.py
      - pipeline/core/base/cli.py
      - pipeline/core/base/cpu_dispatch.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/campaign.py
      - pipeline/core/inputs/input_checks.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/inputs/recordings.py
      - pipeline/stages/check_params.py
    params:
      - params.yaml:
    outs:
      - reports/checks/params.json:
          cache: false
          # persist: a refused check leaves the tracked record (DVC would delete it first)
          persist: true

  simulate:
    wdir: ..
    cmd: python -m pipeline.stages.simulate
    deps:
      - pipeline/core/base/cli.py
      - pipeline/core/base/feature_names.py
      - pipeline/core/base/files.py
      - pipeline/core/base/geo.py
      - pipeline/core/base/names.py
      - pipeline/core/base/params.py
      - pipeline/core/base/paths.py
      - pipeline/core/base/progress.py
      - pipeline/core/base/registry.py
      - pipeline/core/base/schema.py
      - pipeline/core/base/yaml_safe.py
      - pipeline/core/inputs/radar_layouts.py
      - pipeline/core/inputs/radar_mcap.py
      - pipeline/core/simulator/profiles.py
      - pipeline/core/simulator/radar.py
      - pipeline/core/simulator/scenario.py
      - pipeline/core/simulator/simulation.py
      - pipeline/core/simulator/site.py
      - pipeline/core/simulator/writers.py
      - pipeline/stages/simulate.py
      - reports/checks/params.json
    params:
      - simulate
    outs:
      - raw/simulated
