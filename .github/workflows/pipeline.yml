# Reproduce the pipeline on every push / pull request and put the numbers in the job summary:
# `dvc metrics diff`, `dvc params diff` against main, and PointNet's per-class table.
# For your own repository: set DVC_REMOTE secrets (or leave none: the simulated campaign is
# regenerated from params.yaml) and adjust BASE if your default branch is not main.
name: pipeline

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

concurrency:
  group: pipeline-${{ github.ref }}
  cancel-in-progress: true

env:
  DVC_NO_ANALYTICS: "1"
  PYTHONUNBUFFERED: "1"
  # torch is pinned to a CPU build; PyPI's default wheel would pull CUDA.
  PIP_EXTRA_INDEX_URL: https://download.pytorch.org/whl/cpu
  BASE: origin/main

jobs:
  repro:
    runs-on: ubuntu-latest
    timeout-minutes: 180
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0  # `dvc metrics diff main` needs main's commits

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Set up
        run: |
          python -m venv .venv
          . .venv/bin/activate
          pip install -q -e '.[test]'
          dvc version

      - name: Restore the DVC cache (run cache lets unchanged stages skip)
        uses: actions/cache@v4
        with:
          path: .dvc/cache
          key: dvc-cache-${{ hashFiles('dvc.lock', 'raw/dvc.lock', 'params.yaml') }}
          restore-keys: dvc-cache-

      - name: Pull data (only when a DVC remote is configured)
        run: |
          . .venv/bin/activate
          if [ -n "$(dvc remote list)" ]; then dvc pull --allow-missing || true; fi

      - name: dvc repro
        run: |
          . .venv/bin/activate
          dvc repro
          dvc status

      - name: Job summary (metrics and params against main, per-class table)
        if: always()
        run: |
          . .venv/bin/activate
          git fetch --no-tags origin +refs/heads/main:refs/remotes/origin/main || true
          {
            echo "## Metrics: workspace vs \`$BASE\`"
            echo
            dvc metrics diff "$BASE" --md || echo "(no metrics to compare)"
            echo
            echo "## Params: workspace vs \`$BASE\`"
            echo
            dvc params diff "$BASE" --md || echo "(no params to compare)"
            echo
            if [ -f reports/pointnet/per_class.md ]; then cat reports/pointnet/per_class.md; fi
            echo
            if [ -f reports/comparison.md ]; then cat reports/comparison.md; fi
          } >> "$GITHUB_STEP_SUMMARY"

      - name: Plots against main (HTML)
        if: always()
        run: |
          . .venv/bin/activate
          dvc plots diff "$BASE" -o dvc_plots || dvc plots show -o dvc_plots || true

      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: reports
          path: |
            reports/
            dvc_plots/
          if-no-files-found: warn
