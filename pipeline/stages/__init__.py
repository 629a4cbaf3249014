"""The DVC stages: one module per stage command, named as the stage is (`python -m
pipeline.stages.<stage>`).

Each is thin: it parses its arguments through pipeline.core.base.cli and calls the core.
"""
