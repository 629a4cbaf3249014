"""Models and their training: PointNet and its variants, the training step and loop, baselines,
resumable checkpoints, distributed training, model files and inference.
"""
