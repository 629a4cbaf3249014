# Written by `python -m pipeline.recordings --write` from recordings/stages.template.yaml:
# edit that file and rerun the command, not this one.
vars:
  - ../../params.yaml
  - recording: "rec05_buildings_low"
stages:
  ingest:
    wdir: ../..
    cmd: python -m pipeline.ingest --recording ${recording}
    deps:
      - pipeline/core/boxes.py
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/doctor.py
      - pipeline/core/features.py
      - pipeline/core/flightlog.py
      - pipeline/core/geo.py
      - pipeline/core/ingestion.py
      - pipeline/core/io.py
      - pipeline/core/labels_io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/progress.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/radar_mcap.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/ingest.py
      - reports/checks/inputs.json
      - ${data.campaign}/campaign.yaml
      - ${data.campaign}/radar/${recording}.mcap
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
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/gate.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/progress.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/core/synchronise.py
      - pipeline/sync.py
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/sync/poses/${recording}.parquet
      - processed/sync/offsets.json
      - ${data.campaign}/campaign.yaml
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
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/gate.py
      - pipeline/core/gps_labels.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/label_gps.py
      - reports/checks/inputs.json
      - processed/sync/points/${recording}.parquet
      - ${data.campaign}/campaign.yaml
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
      - pipeline/core/campaign.py
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/geo.py
      - pipeline/core/io.py
      - pipeline/core/labels_io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/radar_layouts.py
      - pipeline/core/regions.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/label_region.py
      - reports/checks/inputs.json
      - processed/sync/points/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - ${data.campaign}/campaign.yaml
    params:
      - data.campaign
    outs:
      - processed/labels/region/${recording}.parquet
      - processed/stats/label_region/${recording}.json

  merge_labels:
    wdir: ../..
    cmd: python -m pipeline.merge_labels --recording ${recording}
    deps:
      - pipeline/core/boxes.py
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/io.py
      - pipeline/core/label_report.py
      - pipeline/core/labels_io.py
      - pipeline/core/merge.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/merge_labels.py
      - reports/checks/inputs.json
      - processed/ingest/points/${recording}.parquet
      - processed/sync/points/${recording}.parquet
      - processed/labels/gps/${recording}.parquet
      - processed/labels/region/${recording}.parquet
      - processed/ingest/inputs/${recording}.json
      - ${data.campaign}/campaign.yaml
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
      - pipeline/core/cli.py
      - pipeline/core/extra_inputs.py
      - pipeline/core/features.py
      - pipeline/core/io.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/extra_inputs.py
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
      - pipeline/core/cli.py
      - pipeline/core/features.py
      - pipeline/core/io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/core/splitting.py
      - pipeline/split.py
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
      - pipeline/core/cli.py
      - pipeline/core/extra_inputs.py
      - pipeline/core/features.py
      - pipeline/core/io.py
      - pipeline/core/packing.py
      - pipeline/core/params.py
      - pipeline/core/paths.py
      - pipeline/core/points.py
      - pipeline/core/registry.py
      - pipeline/core/schema.py
      - pipeline/core/shards.py
      - pipeline/core/windows.py
      - pipeline/pack.py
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
