"""bench/report.py: the tables of docs/BENCHMARKS.md come from bench/results/*.json, between
markers, and the prose around them stays."""

from __future__ import annotations

import importlib.util
import json

from builders import REPO


def _report():
    spec = importlib.util.spec_from_file_location("bench_report", REPO / "bench/report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


RECORD = {
    "bench": "bench_x",
    "command": "python bench/bench_x.py --n 3",
    "date": "2000-01-01 00:00 UTC",
    "machine": {"label": "CPU Z, 2 CPUs (AVX2; no AVX-512, AVX512-BF16, AMX)"},
    "load_average": [0.5, 0.7],
    "shared": False,
    "matmul_peak_gflops": {"fp32": 80.0},
    "wall_s": 12.0,
    "columns": {"stage": "stage", "wall_s": "wall s"},
    "rows": [{"stage": "a", "wall_s": 1.25}],
    "note": "Target: < 2 s.",
}


def test_tables_replace_only_what_is_between_their_markers(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "bench_x.json").write_text(json.dumps(RECORD))
    doc = tmp_path / "B.md"
    doc.write_text(
        "# B\n\nprose before\n\n<!-- bench:bench_x -->\nold\n<!-- /bench:bench_x -->\n\nafter\n"
    )
    report = _report()
    argv = ["--doc", str(doc), "--results", str(results)]
    assert report.main([*argv, "--check"]) == 1
    assert report.main(argv) == 0
    text = doc.read_text()
    assert "prose before" in text and text.rstrip().endswith("after") and "\nold\n" not in text
    assert (
        "| a | 1.25 | CPU Z, 2 CPUs (AVX2; no AVX-512, AVX512-BF16, AMX) | fp32 80 | 100 % |"
        in text
    )
    assert report.main([*argv, "--check"]) == 0


def test_the_committed_benchmarks_doc_is_what_the_committed_results_give():
    assert _report().main(["--check"]) == 0
