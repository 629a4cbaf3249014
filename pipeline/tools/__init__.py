"""The user tools (doctor, predict, review, export, backfill, recordings, sweep-report,
ablation, crossval): `radar-hazard <tool>` or `python -m pipeline.tools.<tool>`.
"""
