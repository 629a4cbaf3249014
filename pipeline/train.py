"""Stage `train`: fit the PointNet segmentation model on the packed windows.

Adam (lr `train.lr`), batches of `train.batch_size` samples, up to `train.max_epochs` epochs,
early stopping when the validation loss has not improved for `train.patience` epochs; the best
epoch's weights are kept (pipeline.core.training). bf16 autocast on CPU (AMX) or fp32
(`train.precision`); CUDA when present. Window parameters and feature scale come from the
windows' meta.json and are copied into the model directory.

Outputs: models/pointnet/{model.pt, meta.json}; dvclive/train/{metrics.json, plots/} (per-epoch
metrics, no timings); logs/train.json (timings, untracked).
"""

from __future__ import annotations

from dvclive import Live
from pipeline.core import paths
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.features import (
    input_scale,
    load_extra,
    load_extra_meta,
    resolve_features,
    select_inputs,
)
from pipeline.core.io import check_complete, write_json
from pipeline.core.model_io import save_pointnet
from pipeline.core.runtime import resolve_precision, select_device
from pipeline.core.samples import load_samples, load_window_meta
from pipeline.core.schema import FEATURES
from pipeline.core.training import fit

BEST_KEYS = ("train_loss", "val_loss", "val_accuracy", "val_macro_f1")


def run(ctx: StageContext) -> None:
    p = ctx.params.train
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    train = load_samples(ctx.path(paths.WINDOWS_TRAIN))
    val = load_samples(ctx.path(paths.WINDOWS_VAL))
    if train.features.shape[1] != meta.points:
        raise ValueError(
            f"{ctx.path(paths.WINDOWS_TRAIN)}: {train.features.shape[1]} points per sample, "
            f"{ctx.path(paths.WINDOWS_META)} says {meta.points} (rerun the window stage)"
        )
    # train.features (pipeline.core.features): the paper's five, or with the window stage's
    # extra inputs (<split>_extra.npz); the model's in_channels and meta.json follow
    features = resolve_features(p.features)
    extra_meta = load_extra_meta(ctx.path(paths.WINDOWS_EXTRA_META))
    scale = input_scale(meta.scale, (extra_meta or {}).get("scale"), features)
    for s, npz in ((train, paths.WINDOWS_TRAIN), (val, paths.WINDOWS_VAL)):
        extra = load_extra(ctx.path(npz))[0] if features != FEATURES else None
        s.features = select_inputs(s.features, extra, features, str(ctx.path(npz)))
        s.names, s.scale = features, tuple(scale)
    device = select_device()
    print(
        f"train: {p.model} on {device}, precision {p.precision} -> "
        f"{resolve_precision(p.precision, device)}, compile {p.compile}, {p.threads} threads; "
        f"{train.features.shape[0]} train / {val.features.shape[0]} val samples; "
        f"features {list(features)}"
    )
    # dvcyaml=None: dvc.yaml declares the metrics and plots; dvclive must not rewrite it.
    # No wall-clock figure goes to dvclive: its files are tracked outputs (dvc.lock).
    live_dir = ctx.path(paths.TRAIN_LIVE_DIR)
    with Live(dir=str(live_dir), dvcyaml=None, save_dvc_exp=False, report=None) as live:

        def log(row: dict[str, float]) -> None:
            live.log_metric("train/loss", row["train_loss"])
            live.log_metric("val/loss", row["val_loss"])
            live.log_metric("val/accuracy", row["val_accuracy"])
            live.log_metric("val/macro_f1", row["val_macro_f1"])
            live.next_step()

        result = fit(train, val, p, on_epoch=log, device=device)
        best = result.history[result.best_epoch - 1]
        for k in BEST_KEYS:
            live.log_metric(f"best/{k}", best[k], plot=False)
        live.log_metric("best/epoch", result.best_epoch, plot=False)
        live.log_metric("epochs_run", len(result.history), plot=False)
    out_dir = ctx.path(paths.POINTNET_DIR)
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
    )
    write_json({"device": str(device), "history": result.history}, ctx.path(paths.TRAIN_LOG))
    print(
        f"train: best epoch {result.best_epoch} of {len(result.history)}: "
        f"val_loss {best['val_loss']:.4f} val_acc {best['val_accuracy']:.4f} "
        f"val_macro_f1 {best['val_macro_f1']:.4f} -> {out_dir}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("train", __doc__, run, argv)


if __name__ == "__main__":
    main()
