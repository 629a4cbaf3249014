"""Every figure the pipeline draws (matplotlib, Agg), in the class colours of core.base.schema.

`characterisation`: the paper's Figures 4 and 5 (detection areas, power roses, per-recording
bird's-eye views and timelines). `evaluation`: confusion matrices, model comparison, recall by
range, bird's-eye view of predictions. One module each, so a stage depends only on its own.
"""
