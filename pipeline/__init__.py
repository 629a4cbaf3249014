"""Airborne radar perception pipeline: recordings -> labelled dataset -> PointNet -> reports.

Reproduces Arroyo et al., "Segmentation of Drone Collision Hazards in Airborne RADAR
Point Clouds Using PointNet" (IEEE T-ITS 2024). Stage shells are the modules of this
package (one per DVC stage or tool); the library they share is pipeline.core.
"""

import os as _os
import platform as _platform

__version__ = "0.1.0"

# numpy picks its SIMD kernels by CPU when it is imported. Its AVX-512 kernels (X86_V4:
# sin, cos, exp, log, ...) round some results differently in the last bit from its AVX2
# ones, so the simulator wrote other bytes on an AVX-512 CPU than on an AVX2 one, and every
# data stage after it followed (the M300 tracks of rec01, rec02, rec03, rec11). Held at AVX2,
# both write the committed bytes. Every stage runs as `python -m pipeline.<stage>`, so this
# runs before numpy is imported; a value the user sets wins. The only code in a package
# __init__: the check stages list this file as a dep and record numpy's dispatch
# (core.base.cpu_dispatch) in the output every stage depends on, so a change here reruns them.
NUMPY_DISABLED_CPU_FEATURES = "X86_V4 AVX512_ICL AVX512_SPR"
if _platform.machine().lower() in ("x86_64", "amd64"):
    _os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_DISABLED_CPU_FEATURES)
