"""The core library: everything the stages share. No module here imports a stage.

Stages (``pipeline/<stage>.py``, each ``python -m pipeline.<stage>``) are thin shells over
this package: they resolve inputs and outputs, call the core and write atomically.
"""
