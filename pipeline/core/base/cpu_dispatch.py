"""What numpy computes with on this machine: its SIMD dispatch, which decides the last bits of
sin, cos, exp and the like (DESIGN.md "Deterministic").

`pipeline/__init__.py` holds numpy at AVX2 before any stage imports it, so AVX2 and AVX-512
x86-64 machines run the same kernels. `check_params` writes this record into the output every
stage depends on, so whenever it runs with other kernels (a change to pipeline/__init__.py,
one of its deps; or `dvc repro -f raw/dvc.yaml:check_params` after setting
NPY_DISABLE_CPU_FEATURES or moving to another kind of CPU, which DVC cannot see) every stage
reruns instead of outputs computed with other kernels staying marked up to date.
"""

from __future__ import annotations

import os

import numpy as np

ENV = "NPY_DISABLE_CPU_FEATURES"


def numpy_dispatch() -> dict:
    """The dispatch targets numpy enabled here (only what this numpy build can dispatch to,
    so AVX2 and capped AVX-512 machines give the same list) and the setting behind it."""
    umath = np._core._multiarray_umath
    enabled = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f, False)]
    return {"enabled": enabled, ENV: os.environ.get(ENV)}
