"""pipeline/__init__.py holds numpy's SIMD dispatch at AVX2, so the data stages write the same
bytes on AVX2 and AVX-512 CPUs (each stage runs as `python -m pipeline.<stage>`)."""

import json
import os
import platform
import subprocess
import sys

import pytest
from builders import REPO

import pipeline

pytestmark = pytest.mark.skipif(
    platform.machine().lower() not in ("x86_64", "amd64"), reason="the cap is for x86-64"
)

# What numpy enables after `import pipeline`, and a digest of transcendental results whose
# last bits differ between numpy's AVX2 and AVX-512 kernels (sin, cos, exp, log, arctan2).
PROBE = """
import pipeline, numpy as np, hashlib
feats = np._core._multiarray_umath.__cpu_features__
x = np.linspace(-500.0, 500.0, 200_003)
y = np.stack([np.sin(x), np.cos(x), np.exp(x / 100), np.log1p(np.abs(x)), np.arctan2(x, 7.0)])
print(feats["X86_V4"], hashlib.md5(y.tobytes()).hexdigest())
"""


def env_with(value: str | None) -> dict:
    """This environment with NPY_DISABLE_CPU_FEATURES set to ``value`` (None: unset)."""
    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    if value is not None:
        env["NPY_DISABLE_CPU_FEATURES"] = value
    return env


def probe(env_value: str | None) -> tuple[str, str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE],
        env=env_with(env_value),
        capture_output=True,
        text=True,
        check=True,
    )
    assert "cannot disable" not in out.stderr, out.stderr  # the names are this numpy's
    enabled, digest = out.stdout.split()
    return enabled, digest


def test_importing_pipeline_turns_avx512_dispatch_off():
    enabled, _ = probe(None)
    assert enabled == "False"


def test_capped_results_equal_the_avx2_kernels():
    """The default (the cap) computes what numpy held at AVX2 by hand computes; on an AVX-512
    machine an uncapped run would differ in the last bits (seen on the AMD EPYC VM)."""
    _, capped = probe(None)
    _, avx2 = probe(pipeline.NUMPY_DISABLED_CPU_FEATURES)
    assert capped == avx2


def test_a_users_own_setting_wins():
    enabled, _ = probe("AVX512_SPR")  # the user keeps X86_V4 where the CPU has it
    expected = subprocess.run(
        [
            sys.executable,
            "-c",
            "import numpy as np; print(np._core._multiarray_umath.__cpu_features__['X86_V4'])",
        ],
        env=env_with(None),
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert enabled == expected


def check_params_record(tmp_path, env_value: str | None, name: str) -> dict:
    """`python -m pipeline.stages.check_params --no-campaign` in its own process: its output, which
    every stage depends on."""
    out = tmp_path / name
    subprocess.run(
        [sys.executable, "-m", "pipeline.stages.check_params", "--no-campaign"]
        + ["--params", str(REPO / "params.yaml"), "--out-root", str(out)],
        env=env_with(env_value),
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads((out / "reports/checks/params.json").read_text())


def test_check_params_records_the_dispatch_so_a_change_reruns_the_stages(tmp_path):
    capped = check_params_record(tmp_path, None, "capped")
    assert capped["numpy_dispatch"]["NPY_DISABLE_CPU_FEATURES"] == (
        pipeline.NUMPY_DISABLED_CPU_FEATURES
    )
    assert "X86_V4" not in capped["numpy_dispatch"]["enabled"]
    assert check_params_record(tmp_path, None, "again") == capped  # same bytes: no rerun
    other = check_params_record(tmp_path, "AVX512_SPR", "other")
    assert other["numpy_dispatch"] != capped["numpy_dispatch"]
    assert {k: v for k, v in other.items() if k != "numpy_dispatch"} == {
        k: v for k, v in capped.items() if k != "numpy_dispatch"
    }
