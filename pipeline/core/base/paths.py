"""Every path the pipeline reads or writes, named once, relative to the run's root.

Stages join them to their root (``ctx.path(paths.LABELED_POINTS)``); dvc.yaml spells the same
strings, and tests/repo/test_architecture.py checks that each stage's `outs` in dvc.yaml are exactly
STAGE_OUTPUTS[stage] and its data `deps` exactly STAGE_INPUTS[stage] (plus the campaign).
"""

from __future__ import annotations

# checks (every stage depends on CHECK_INPUTS, which depends on CHECK_PARAMS)
CHECK_PARAMS = "reports/checks/params.json"
CHECK_INPUTS = "reports/checks/inputs.json"
# The per-recording stages: one dvc.yaml per recording (its own small dvc.lock), each written
# from the template by `python -m pipeline.tools.recordings --write` (core/inputs/recordings.py).
RECORDINGS_DIR = "recordings"
RECORDING_STAGES_TEMPLATE = "recordings/stages.template.yaml"
RECORDING_DVCYAML = "recordings/{recording}/dvc.yaml"
# stage code_digests: per stage of the template, the sha256 of each module its command runs
# (core/base/code_digests.py); the per-recording stages depend on their file, not on each module
CODE_DIGESTS = "processed/code"
CODE_DIGEST_FILE = "processed/code/{stage}.json"
# Per-recording outputs (each recording's stages write one file each; `{recording}` is the
# template's `${recording}`): the folders above them hold one file per recording plus the
# _manifest.json that the campaign-wide *_report stage writes once every recording is in.
# ingest
INGEST_POINTS = "processed/ingest/points"
INGEST_POINTS_FILE = "processed/ingest/points/{recording}.parquet"
INGEST_POINTS_MANIFEST = "processed/ingest/points/_manifest.json"
INGEST_STATS = "processed/stats/ingest"
INGEST_STATS_FILE = "processed/stats/ingest/{recording}.json"
INGEST_POSES = "processed/ingest/poses"
INGEST_LOGS_REPORT = "processed/ingest/logs.json"  # ingest_logs: logs, drones, warnings
CAMPAIGN_INPUTS = "processed/ingest/inputs"  # per recording: digest of its label inputs
CAMPAIGN_INPUTS_FILE = "processed/ingest/inputs/{recording}.json"
INGEST_REPORT = "reports/data/ingest.json"
# sync
SYNC_OFFSETS = "processed/sync/offsets.json"
SYNC_POSES = "processed/sync/poses"  # per recording: the poses its sync reads
SYNC_POSES_FILE = "processed/sync/poses/{recording}.parquet"
SYNC_POINTS = "processed/sync/points"
SYNC_POINTS_FILE = "processed/sync/points/{recording}.parquet"
SYNC_POINTS_MANIFEST = "processed/sync/points/_manifest.json"
SYNC_STATS = "processed/stats/sync"
SYNC_STATS_FILE = "processed/stats/sync/{recording}.json"
SYNC_REPORT = "reports/data/sync.json"
# labelling
GPS_LABELS = "processed/labels/gps.parquet"
GPS_LABELS_DIR = "processed/labels/gps"
GPS_LABELS_FILE = "processed/labels/gps/{recording}.parquet"
GPS_STATS = "processed/stats/label_gps"
GPS_STATS_FILE = "processed/stats/label_gps/{recording}.json"
GPS_REPORT = "reports/labels/gps.json"
REGION_LABELS = "processed/labels/region.parquet"
REGION_LABELS_DIR = "processed/labels/region"
REGION_LABELS_FILE = "processed/labels/region/{recording}.parquet"
REGION_STATS = "processed/stats/label_region"
REGION_STATS_FILE = "processed/stats/label_region/{recording}.json"
REGION_REPORT = "reports/labels/region.json"
LABELED_POINTS = "processed/labeled/points"
LABELED_POINTS_FILE = "processed/labeled/points/{recording}.parquet"
LABELED_POINTS_MANIFEST = "processed/labeled/points/_manifest.json"
MERGE_STATS = "processed/stats/merge_labels"
MERGE_STATS_FILE = "processed/stats/merge_labels/{recording}.json"
LABEL_REPORTS = "reports/labels"
DATASET_MD = "reports/labels/dataset.md"
DATASET_JSON = "reports/labels/dataset.json"
QUALITY_MD = "reports/labels/quality.md"
QUALITY_JSON = "reports/labels/quality.json"
CHARACTERISATION = "reports/characterisation"
# extra inputs (stage extra_inputs, per recording): core.dataset.features.EXTRA_FEATURES of every
# labelled return, in that recording's labelled-points row order; the window stage packs them
EXTRA_INPUTS = "processed/extra_inputs"
EXTRA_INPUTS_FILE = "processed/extra_inputs/{recording}.parquet"
EXTRA_INPUTS_MANIFEST = "processed/extra_inputs/_manifest.json"
EXTRA_INPUTS_STATS = "processed/stats/extra_inputs"
EXTRA_INPUTS_STATS_FILE = "processed/stats/extra_inputs/{recording}.json"
EXTRA_INPUTS_REPORT = "reports/data/extra_inputs.json"
# dataset: split and window run per recording (recordings/<rec>/dvc.yaml), then the
# campaign-wide `window` stage checks the split, oversamples, fits the scale and indexes
SPLIT_DIR = "processed/split"  # per recording: its window table with block and split
SPLIT_FILE = "processed/split/{recording}.parquet"
SPLIT_MANIFEST = "processed/split/_manifest.json"
SPLIT_STATS = "processed/stats/split"
SPLIT_STATS_FILE = "processed/stats/split/{recording}.json"
SPLIT_REPORT = "reports/data/split.json"
OVERSAMPLE_REPORT = "reports/data/oversample.json"
SHORTCUTS_JSON = "reports/data/shortcuts.json"  # stage shortcuts
SHORTCUTS_MD = "reports/data/shortcuts.md"
# per recording: its samples (train copy 0, val, val_all), raw inputs, its own row numbers
PACKED = "processed/packed"
PACKED_DIR = "processed/packed/{recording}"
WINDOW_STATS = "processed/stats/window"
WINDOW_STATS_FILE = "processed/stats/window/{recording}.json"
WINDOWS_DIR = "processed/windows"
WINDOWS_META = "processed/windows/meta.json"  # window parameters + feature scale
# one folder per split (pipeline.core.dataset.shards: index.json over the per-recording shards of
# processed/packed, with the scale and point offsets they are read with; the paper's inputs
# in `features`, the extra ones, core.dataset.features, in `extra`)
WINDOWS_TRAIN = "processed/windows/train"
WINDOWS_VAL = "processed/windows/val"
WINDOWS_VAL_ALL = "processed/windows/val_all"
WINDOWS_COPIES = "processed/windows/copies"  # the oversampled copies' shards (train reads them)
TRAIN_WINDOWS = "processed/windows/train_samples.parquet"  # the oversampling table
WINDOWS_EXTRA_META = "processed/windows/extra_meta.json"  # the extra inputs' names and scale
WINDOW_REPORT = "reports/data/window.json"
# models
MODELS_DIR = "models"
POINTNET_DIR = "models/pointnet"
RANDOM_FOREST_DIR = "models/random_forest"
XGBOOST_DIR = "models/xgboost"
TRAIN_LIVE_DIR = "dvclive/train"
TRAIN_METRICS = "dvclive/train/metrics.json"
TRAIN_PLOTS = "dvclive/train/plots/metrics"
TRAIN_LOG = "logs/train.json"  # timings: untracked, never an output
# the train stage's resume state: outside every DVC output (git-ignored), removed on success
TRAIN_CHECKPOINT = "models/pointnet.checkpoint.pt"
# in every model directory: its training inputs' quantiles and per-class ranges
INPUT_RANGES_FILE = "input_ranges.json"
# stage train_pose_free: the same PointNet on the inputs that need no host pose,
# predict's fallback for a recording without a flight log
POINTNET_POSE_FREE_DIR = "models/pointnet_pose_free"
TRAIN_POSE_FREE_LIVE_DIR = "dvclive/train_pose_free"
TRAIN_POSE_FREE_METRICS = "dvclive/train_pose_free/metrics.json"
TRAIN_POSE_FREE_PLOTS = "dvclive/train_pose_free/plots/metrics"
TRAIN_POSE_FREE_LOG = "logs/train_pose_free.json"
TRAIN_POSE_FREE_CHECKPOINT = "models/pointnet_pose_free.checkpoint.pt"
# evaluation
REPORTS = "reports"
METRICS = "reports/metrics.json"
COMPARISON_MD = "reports/comparison.md"
COMPARISON_CSV = "reports/comparison.csv"
EVALUATE_REPORT = "reports/data/evaluate.json"
FIGURES = "reports/figures"
PLOTS = "reports/plots"
REPORT_MD = "reports/report.md"
# a few headline numbers per model for `dvc exp show` (metrics.json has them all),
# and the train section as the preset resolved it (what ran: model, inputs, schedule)
HEADLINE_METRICS = "reports/headline.json"
TRAIN_CONFIG = "reports/train_config.json"
# studies (tools, not DVC stages) write under reports/studies/; the committed records there
# have descriptive names and a CARD.md each (reports/studies/README.md is the index)
SWEEP_DIR = "reports/studies/sweep"
# unseen flights and sites (stages generalise_*): campaigns simulated with generalise.seeds
# (and at generalise.sites), each run through the labelling chain with --campaign
# generalise_campaign(seed) and --out-root generalise_root(seed) (site_campaign(site),
# site_root(site)), so its outputs are generalise_root(seed)/<the paths above>
GENERALISE_RAW = "raw/generalise"
GENERALISE_DIR = "processed/generalise"
GENERALISATION = "reports/generalisation"
GENERALISATION_METRICS = "reports/generalisation/metrics.json"
# stage track: per validation recording its confirmed tracks and obstacle map;
# reports/tracks/metrics.json is copied into reports/metrics.json `tracks` by evaluate
TRACKS_DIR = "processed/tracks"
TRACKS_REPORTS = "reports/tracks"
TRACKS_METRICS = "reports/tracks/metrics.json"
# leave-flights-out cross-validation (python -m pipeline.tools.crossval; not a DVC stage)
CROSSVAL_WORK = "processed/crossval"
CROSSVAL_DIR = "reports/studies/crossval"
ABLATION_DIR = "reports/studies/ablation"  # pipeline.tools.ablation


def model_dir(name: str) -> str:
    """models/<name>: a trained model directory (meta.json + weights)."""
    return f"{MODELS_DIR}/{name}"


def model_report_dir(name: str) -> str:
    """reports/<name>: one model's per-class tables and figures."""
    return f"{REPORTS}/{name}"


def generalise_campaign(seed: int | str) -> str:
    """raw/generalise/seed<N>: the unseen campaign simulated with seed N."""
    return f"{GENERALISE_RAW}/seed{seed}"


def generalise_root(seed: int | str) -> str:
    """processed/generalise/seed<N>: the --out-root of seed N's labelling chain."""
    return f"{GENERALISE_DIR}/seed{seed}"


def site_campaign(site: int) -> str:
    """raw/generalise/site<N>: the unseen campaign simulated at site N (generalise.sites)."""
    return f"{GENERALISE_RAW}/site{site}"


def site_root(site: int) -> str:
    """processed/generalise/site<N>: the --out-root of site N's labelling chain."""
    return f"{GENERALISE_DIR}/site{site}"


def unseen_root(campaign: str) -> str:
    """processed/generalise/<campaign>: the --out-root of the labelling chain of one of the
    user's unseen campaigns (generalise.campaigns, e.g. raw/other-day)."""
    return f"{GENERALISE_DIR}/{campaign}"


# The per-recording stage that runs each per-recording shell (`python -m pipeline.<shell>
# --recording`): recordings/stages.template.yaml groups them, a test checks this matches it.
RECORDING_STAGE_OF_SHELL = {
    "ingest": "ingest",
    "sync": "label",
    "label_gps": "label",
    "label_region": "label",
    "merge_labels": "label",
    "extra_inputs": "label",
    "split": "pack",
    "pack": "pack",
}


def recording_stage(shell: str, recording: str) -> str:
    """The DVC address of the recording's stage that runs ``shell`` (a stage module's name:
    `merge_labels` runs in `label`), as `dvc repro` and `dvc status` name it."""
    return f"{RECORDING_DVCYAML.format(recording=recording)}:{RECORDING_STAGE_OF_SHELL[shell]}"


def code_digest(stage: str) -> str:
    """processed/code/<stage>.json: the code digest a per-recording stage depends on."""
    return CODE_DIGEST_FILE.format(stage=stage)


def per_recording(template: str, recording: str) -> str:
    """A per-recording path (a `*_FILE` template above) for one recording."""
    return template.format(recording=recording)
