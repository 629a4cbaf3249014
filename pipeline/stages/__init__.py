"""One module per DVC stage command, named as the stage (python -m pipeline.stages.<stage>)."""
