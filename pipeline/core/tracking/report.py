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
    "objects",
    "objects_confirmed",
    "object_windows",
    "cpa_scored_windows",
)


def per_class_frame(summary: dict) -> pl.DataFrame:
    return pl.DataFrame(
        [{"class": c, **{k: v.get(k) for k in PER_CLASS_KEYS}}
         for c, v in summary["per_class"].items()],
        schema={"class": pl.String, **{k: pl.Float64 for k in PER_CLASS_KEYS}},
        strict=False,
    )  # fmt: skip


def _cell(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.0f}" if abs(v) >= 100 else f"{v:.3f}"
    return str(v)


def tracks_markdown(summary: dict, figures: list[str]) -> str:
    head = ["class", *PER_CLASS_KEYS]
    lines = [
        "# Tracks (stage `track`)",
        "",
        f"Confirmed tracks against the simulator's truth objects (match within "
        f"{summary['match_m']} m), every validation recording "
        f"({summary['flight_hours'] * 60:.1f} min of flight).",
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
    lines += [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"
