"""Stage `train`: fit the PointNet segmentation model on the packed windows.

Adam (lr `train.lr`), batches of `train.batch_size` samples, up to `train.max_epochs` epochs,
early stopping when the validation loss has not improved for `train.patience` epochs; the best
epoch's weights are kept (pipeline.core.learning.train). bf16 autocast on CPU (AMX) or fp32
(`train.precision`); CUDA when present. Window parameters and feature scale come from the
windows' meta.json and are copied into the model directory.

`train.devices` x `train.nodes` > 1: the stage re-executes itself under `torch.distributed.run`
(`torchrun --nproc-per-node N -m pipeline.stages.train` works directly too):
DistributedDataParallel,
gloo on CPU, NCCL on CUDA; rank 0 writes every output (pipeline.core.learning.distributed).
After every epoch the state is checkpointed (models/pointnet.checkpoint.pt, outside the DVC
outputs): a killed run resumes from it when the stage runs again with the same params, data
and code, and ends with the same model; the checkpoint is removed once the model is written
(pipeline.core.learning.checkpoint).

Outputs: models/pointnet/{model.pt, meta.json, input_ranges.json}; dvclive/train/{metrics.json,
plots/} (per-epoch metrics, no timings); logs/train.json (timings, untracked).
input_ranges.json holds the training inputs' quantiles and per-class ranges
(pipeline.core.learning.input_ranges: predict warns on a recording outside them); meta.json `needs`
says which inputs the model needs (a flight log for the pose inputs) and `fallback` names the
pose-free model.

`--pose-free` (stage `train_pose_free`): the same training on the inputs of `train.features`
that need no host pose (core.dataset.features.pose_free: the paper's five of the default), written
to
models/pointnet_pose_free (dvclive/train_pose_free, logs/train_pose_free.json): the model
predict falls back to for a recording without a flight log.
"""

from __future__ import annotations

import os
from contextlib import nullcontext
from pathlib import Path

from dvclive import Live
from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete, write_json
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.dataset.features import feature_set_name, needs_pose, resolve_features
from pipeline.core.dataset.features import pose_free as pose_free_inputs
from pipeline.core.dataset.samples import load_training_samples, load_window_meta
from pipeline.core.learning import distributed
from pipeline.core.learning.checkpoint import Checkpoint, run_key
from pipeline.core.learning.input_ranges import input_ranges
from pipeline.core.learning.model_io import save_pointnet
from pipeline.core.learning.runtime import resolve_precision, select_device
from pipeline.core.learning.train import fit

BEST_KEYS = ("train_loss", "val_loss", "val_accuracy", "val_macro_f1")


def stage_argv(ctx: StageContext) -> list[str]:
    """This stage's command line, for the ranks torchrun starts."""
    argv = ["--params", str(ctx.args.params), "--out-root", str(ctx.args.out_root)]
    argv += ["--pose-free"] if ctx.args.pose_free else []
    return argv + (["--debug"] if ctx.args.debug else [])


def outputs(pose_free: bool) -> dict[str, str]:
    """The paths of the train stage (models/pointnet) or of train_pose_free."""
    if pose_free:
        return {
            "model": paths.POINTNET_POSE_FREE_DIR,
            "live": paths.TRAIN_POSE_FREE_LIVE_DIR,
            "log": paths.TRAIN_POSE_FREE_LOG,
            "checkpoint": paths.TRAIN_POSE_FREE_CHECKPOINT,
        }
    return {
        "model": paths.POINTNET_DIR,
        "live": paths.TRAIN_LIVE_DIR,
        "log": paths.TRAIN_LOG,
        "checkpoint": paths.TRAIN_CHECKPOINT,
    }


def run(ctx: StageContext) -> None:
    p = ctx.params.train
    cmd = distributed.relaunch_command(p.devices, p.nodes, stage_argv(ctx))
    if cmd is not None:  # devices x nodes > 1: become torchrun (same pid for DVC)
        print(f"train: {p.devices} process(es) x {p.nodes} node(s): {' '.join(cmd)}", flush=True)
        os.execv(cmd[0], cmd)
    replica = distributed.init()  # None: one process, no torchrun
    try:
        _run(ctx, replica)
    finally:
        distributed.shutdown()


def _run(ctx: StageContext, replica: distributed.Replica | None) -> None:
    p = ctx.params.train
    main = replica is None or replica.is_main
    inputs = check_complete(ctx.path(paths.WINDOWS_DIR), "window")["content_sha256"]
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    # train.features (pipeline.core.dataset.features): the paper's five, or with the window stage's
    # extra inputs (the shards' `extra` arrays); the model's in_channels and meta.json follow
    pose_free = bool(getattr(ctx.args, "pose_free", False))
    out = outputs(pose_free)
    spec = list(pose_free_inputs(resolve_features(p.features))) if pose_free else p.features
    train, val, features, scale = load_training_samples(ctx.root, meta, spec)
    device = replica.device if replica else select_device()
    world = replica.world if replica else 1
    threads = distributed.thread_share(p.threads)
    if main:
        print(
            f"train: {p.model} on {device}, precision {p.precision} -> "
            f"{resolve_precision(p.precision, device)}, compile {p.compile}, {threads} threads"
            + (f" x {world} processes ({replica.backend})" if replica else "")
            + f"; {train.features.shape[0]} train / {val.features.shape[0]} val samples; "
            f"features {list(features)}"
        )
    key = run_key({**p.model_dump(), **({"pose_free": True} if pose_free else {})}, inputs, world)
    ckpt = Checkpoint(ctx.path(out["checkpoint"]), key)
    result = _fit_logged(ctx.path(out["live"]), train, val, p, device, ckpt, replica)
    if not main:
        return  # only rank 0 writes
    best = result.history[result.best_epoch - 1]
    out_dir = ctx.path(out["model"])
    _save_model(out_dir, result, p, meta, train, val, features, scale, pose_free)
    write_json(
        {
            "device": str(device),
            "processes": world,
            "threads": threads,
            "checkpoint": ckpt.note,
            "history": result.history,
        },
        ctx.path(out["log"]),
    )
    # the effective configuration (the preset filled in), shown by `dvc exp show` as metrics;
    # the train stage's alone (train_pose_free is the same training on fewer inputs)
    if not pose_free:
        resolved = {k: getattr(p, k) for k in ("preset", "model", "lr_schedule", "class_weights")}
        resolved |= {"max_epochs": p.max_epochs, "features": feature_set_name(features)}
        write_json(resolved, ctx.path(paths.TRAIN_CONFIG))
    ckpt.remove()  # the model is written: nothing to resume
    print(
        f"train: best epoch {result.best_epoch} of {len(result.history)}: "
        f"val_loss {best['val_loss']:.4f} val_acc {best['val_accuracy']:.4f} "
        f"val_macro_f1 {best['val_macro_f1']:.4f} -> {out_dir}"
    )


def _fit_logged(live_dir: Path, train, val, p, device, ckpt: Checkpoint, replica):
    """fit(), each epoch's metrics and the best epoch's logged to dvclive by rank 0."""
    main = replica is None or replica.is_main
    # dvcyaml=None: dvc.yaml declares the metrics and plots; dvclive must not rewrite it.
    # No wall-clock figure goes to dvclive: its files are tracked outputs (dvc.lock).
    live_ctx = (
        Live(dir=str(live_dir), dvcyaml=None, save_dvc_exp=False, report=None)
        if main
        else nullcontext()  # only rank 0 writes
    )
    with live_ctx as live:

        def log(row: dict[str, float]) -> None:
            live.log_metric("train/loss", row["train_loss"])
            live.log_metric("val/loss", row["val_loss"])
            live.log_metric("val/accuracy", row["val_accuracy"])
            live.log_metric("val/macro_f1", row["val_macro_f1"])
            live.next_step()

        result = fit(
            train,
            val,
            p,
            on_epoch=log if main else None,
            device=device,
            checkpoint=ckpt,
            replica=replica,
        )
        if main:
            best = result.history[result.best_epoch - 1]
            for k in BEST_KEYS:
                live.log_metric(f"best/{k}", best[k], plot=False)
            live.log_metric("best/epoch", result.best_epoch, plot=False)
            live.log_metric("epochs_run", len(result.history), plot=False)
    return result


def _save_model(
    out_dir: Path, result, p, meta, train, val, features, scale, pose_free: bool
) -> None:
    """The model directory: weights, meta.json (the best epoch's figures, what the model needs
    and the pose-free model to fall back to) and the training inputs' ranges."""
    best = result.history[result.best_epoch - 1]
    ranges = input_ranges(train.features, train.labels, features, scale, CLASS_NAMES)
    fallback = None
    if needs_pose(features) and not pose_free:
        fallback = Path(paths.POINTNET_POSE_FREE_DIR).name
    save_pointnet(
        result.model,
        p,
        meta,
        out_dir,
        {
            "best_epoch": result.best_epoch,
            "epochs_run": len(result.history),
            "stopped_early": result.stopped_early,
            "best": {k: best[k] for k in BEST_KEYS},
            "train_samples": train.features.shape[0],
            "val_samples": val.features.shape[0],
        },
        features=features,
        scale=scale,
        name=out_dir.name,
        input_ranges=ranges,
        fallback=fallback,
    )


def _args(ap) -> None:
    ap.add_argument(
        "--pose-free",
        action="store_true",
        help="train on the inputs that need no host pose, into models/pointnet_pose_free "
        "(stage train_pose_free)",
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("train", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
