data:
  campaign: raw/simulated
  recordings:
  - rec01_m300_zigzag
  - rec02_m300_radial
  - rec03_m300_vertical
  - rec04_mini_manual
  - rec05_buildings_low
  - rec06_circuit_27
  - rec07_m300_zigzag
  - rec08_mixed
  - rec09_mini_buildings
  - rec10_furniture_low
  - rec11_m300_radial
  - rec12_circuit_09
simulate:
  profile: paper
  seed: 0
  # 0: Strathaven; any other number: another airfield drawn from it (docs/SIMULATOR.md)
  site: 0
  out: raw/simulated
  manual_miss_rate: 0.01
  radar_clock_offset_s: 0.0
  target_clock_offset_s: 0.0
  target_log_latency_s:
  - 0.05
  - 0.25
  duration_scale: 1.0
ingest:
  max_stamp_skew_s: 5.0
sync:
  max_gap_s: 1.0
  estimate_offset: false
  offset_search_s: 1.5
gate:
  range_accuracy_m: 0.3
  azimuth_accuracy_deg: 1.0
  elevation_accuracy_deg: 1.0
  epsilon_m: 1.5
label_region: {}
merge_labels:
  precedence:
  - manual_box
  - manual
  - auto_gps
  - region
characterise:
  min_returns: 50
  range_bin_m: 5.0
  angle_bin_deg: 5.0
  plot_max_points: 50000
split:
  block_s: 10.0
  val_fraction: 0.25
  seed: 0
  min_block_s: 1.0
  guard_windows: 1
  class_val_min: 0.15
  class_val_max: 0.35
  search_candidates: 1024
  require_stratified: true
oversample:
  airplane_fraction: 0.02
  seed: 0
  jitter_m: 0.0
  power_jitter_db: 0.0
window:
  length_ms: 200.0
  points: 256
  seed: 0
  scale_percentile: 99.0
  shard_samples: 2048
train:
  # preset: tuned | paper (pipeline.core.base.params.TRAIN_PRESETS). It fills model, features,
  # lr_schedule, max_epochs and class_weights where they are null here; a value set here or
  # with -S wins.
  #   tuned: the default (reports/studies/ablation_inputs_sites, 3 seeds, scored at other
  #     airfields): the half-width one-TNet, one input more than the paper's (`revisits`,
  #     the returns seen near each one in the 2 s before it), a cosine learning-rate
  #     schedule over 5 epochs, the loss weighted per class by the inverse square root of
  #     its share of the training samples' points.
  #   paper: the paper's configuration (one_tnet, the five paper inputs, constant rate,
  #     4 epochs, unweighted loss): dvc exp run -S train.preset=paper
  preset: tuned
  model: null
  features: null
  lr_schedule: null
  lr: 0.001
  batch_size: 32
  max_epochs: null
  patience: 2
  class_weights: null
  seed: 0
  precision: auto
  threads: 2
  compile: true
  devices: 1
  nodes: 1
baselines:
  # null: the same inputs as the PointNet (train.features as train.preset fills it), so that
  # the comparison measures the model, not the inputs; train_baselines also trains the same
  # two on the paper's five (models/<kind>_paper: the second row)
  features: null
  random_forest:
    n_estimators: 100
    max_depth: 20
    min_samples_leaf: 1
    max_train_points: 300000
    seed: 0
  xgboost:
    n_estimators: 100
    max_depth: 8
    learning_rate: 0.2
    max_train_points: 300000
    seed: 0
evaluate:
  range_bins_m:
  - 0
  - 10
  - 20
  - 30
  - 40
  - 60
  - 80
  - 100
  - 150
  bev_recording: null
  range_min_support: 20
  confusion_plot_max_rows: 20000
generalise:
  # The simulated unseen-flight protocol: campaigns simulated with these seeds at the same
  # airfield (only for a simulated data.campaign: `python -m pipeline.tools.recordings --write --campaign DIR` empties
  # it for any other). [] with no campaigns below turns generalise off.
  seeds:
  - 1
  - 2
  # Other airfields (protocol unseen_site): a campaign simulated at each of these sites
  # (simulate.site), with new flights; emptied like seeds for a campaign of your own.
  sites:
  - 1
  - 2
  duration_scale: 0.25
  # Your own unseen campaigns (e.g. [raw/other-day]), each scored against its labels.
  campaigns: []
# Stage `track` and `predict --tracks`: detections per window (DBSCAN on ENU and
# Doppler), the obstacle map, the constant-velocity EKF tracker, CPA alerts, the evaluation.
tracks:
  model: pointnet
  hazard_classes: [m300, airplane, mini]
  eps_m: 4.0
  doppler_scale_s: 0.5
  # a single return makes a detection, but an airplane's needs two: lone returns the model
  # calls airplane are mostly far clutter (on the default run's validation recordings its
  # detection precision fell from 0.96 to 0.46 with one), while the Mini is often seen with
  # a single return (a third of its missed windows inside 40 m needed two)
  min_returns: 1
  min_returns_by_class: {airplane: 2}
  obstacle_voxel_m: 5.0
  obstacle_min_returns: 3
  accel_sigma_mps2: 3.0
  pos_sigma_m: 1.5
  vr_sigma_mps: 0.5
  init_speed_sigma_mps: 20.0
  gate_chi2: 16.0
  confirm_m: 3
  confirm_n: 5
  delete_misses: 5
  max_gap_s: 2.0
  match_m: 10.0
  cpa_min_lead_s: 3.0
  cpa_max_lead_s: 10.0
  range_bins_m: [0, 25, 50, 75, 100, 150, 200, 300]
  alert:
    warning_cpa_m: 20.0
    warning_tcpa_s: 10.0
    caution_cpa_m: 50.0
    caution_tcpa_s: 20.0
    advisory_range_m: 100.0
