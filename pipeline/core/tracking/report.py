"""Tables of stage `track` (reports/tracks/)."""

from __future__ import annotations

import polars as pl

PER_CLASS_KEYS = (
    "precision",
    "recall",
    "mota",
    "motp",
    "idf1",
    "id_switches",
    "fragmentations",
    "first_confirmed_range_m",
    "cpa_error_m",
    "cpa_estimate_error_m",
    "objects",
    "objects_confirmed",
    "object_windows",
    "cpa_scored_windows",
)


# per_class.csv: the table of tracks.md and its section on the paper's ranges
CSV_KEYS = (
    *PER_CLASS_KEYS,
    "first_confirmed_max_m",
    "paper_range_m",
    "recall_in_paper_range",
    "object_windows_in_paper_range",
)


def per_class_frame(summary: dict) -> pl.DataFrame:
    return pl.DataFrame(
        [{"class": c, **{k: v.get(k) for k in CSV_KEYS}}
         for c, v in summary["per_class"].items()],
        schema={"class": pl.String, **{k: pl.Float64 for k in CSV_KEYS}},
        strict=False,
    )  # fmt: skip


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3f}"
    return str(v)


TRUTH_SOURCES = {
    "simulator": "the simulator's truth objects",
    "gps": "the cooperative targets' GPS logs (where their gate labelled returns)",
}

PAPER_RANGE_COLUMNS = (
    ("paper_range_m", "paper's farthest detection (m)"),
    ("first_confirmed_range_m", "first confirmed, median (m)"),
    ("first_confirmed_max_m", "first confirmed, farthest (m)"),
    ("recall_in_paper_range", "detection recall inside the paper's range"),
    ("object_windows_in_paper_range", "object windows there"),
)


def tracks_markdown(summary: dict, figures: list[str]) -> str:
    head = ["class", *PER_CLASS_KEYS]
    truth = TRUTH_SOURCES[summary.get("truth", "simulator")]
    lines = [
        "# Tracks (stage `track`)",
        "",
        f"Confirmed tracks against {truth} (match within {summary['match_m']} m), every "
        f"validation recording ({summary['flight_hours'] * 60:.1f} min of flight).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for c, v in summary["per_class"].items():
        lines.append("| " + " | ".join([c, *(_cell(v.get(k)) for k in PER_CLASS_KEYS)]) + " |")
    lines += [
        "",
        f"False confirmed tracks: {summary['false_tracks']} of {summary['confirmed_tracks']} "
        f"({_cell(summary['false_tracks_per_hour'])} per hour).",
        "",
    ]
    if summary.get("unscored_classes"):
        lines += [
            f"Not scored (no cooperative target of the class has a GPS log): "
            f"{', '.join(summary['unscored_classes'])}; their tracks are left out of the "
            "counts above.",
            "",
        ]
    lead = "-".join(f"{v:g}" for v in summary.get("cpa_lead_s", ())) or "some"
    lines += [
        f"`cpa_error_m`: the predicted closest approach against the one that happened, "
        f"{lead} s before it; `cpa_estimate_error_m`: against the closest "
        "approach of the target's own motion at that moment. A straight-line prediction "
        "cannot foresee a turn made later: the gap between the two is the targets' "
        "manoeuvres, not the tracker (cpa_error.csv: `true_cpa_m`, `motion_cpa_m` per window).",
        "",
    ]
    lines += paper_range_markdown(summary)
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def paper_range_markdown(summary: dict) -> list[str]:
    """How early the warning comes, against how far the paper's Fig. 4 saw each class."""
    rows = [(c, v) for c, v in summary["per_class"].items() if v.get("paper_range_m")]
    if not rows:
        return []
    lines = [
        "## First confirmation against the paper's Fig. 4",
        "",
        "The paper's detection-coverage flights saw the M300 up to almost 90 m and the Mini "
        "below 40 m (the airplane was not characterised); those ranges are the ceiling of "
        "how early a track can be confirmed.",
        "",
        "| class | " + " | ".join(h for _, h in PAPER_RANGE_COLUMNS) + " |",
        "|" + "---|" * (len(PAPER_RANGE_COLUMNS) + 1),
    ]
    for c, v in rows:
        lines.append("| " + " | ".join([c, *(_cell(v.get(k)) for k, _ in PAPER_RANGE_COLUMNS)]))
        lines[-1] += " |"
    return [*lines, ""]
