import json

import numpy as np
import polars as pl
import pytest

from pipeline.core.base.params import MergeLabelsParams
from pipeline.core.base.schema import KEY_DTYPES
from pipeline.core.labelling import label_report
from pipeline.core.labelling.merge_labels import (
    KeyIndex,
    LabelFileError,
    attach_positions,
    load_manual_labels,
    load_truth,
    merge_labels,
    parse_manual_labels,
)


def ingest(recs=("a", "b"), n=6):
    frames = []
    for r in recs:
        frames.append(
            pl.DataFrame(
                {
                    "recording": [r] * n,
                    "stamp_ns": np.repeat(np.arange(n // 2, dtype=np.int64) * 100, 2),
                    "point": np.tile(np.arange(2, dtype=np.int32), n // 2),
                    "x": np.arange(n, dtype=np.float32),
                    "doppler": np.zeros(n, np.float32),
                }
            )
        )
    # shuffled on purpose: the merge sorts by key
    return pl.concat(frames[::-1]).cast(KEY_DTYPES)


def labels(rows):
    return pl.DataFrame(
        rows, schema=["recording", "stamp_ns", "point", "label"], orient="row"
    ).cast({**KEY_DTYPES, "label": pl.Int8})


def test_every_return_once_precedence_and_conflicts():
    pts = ingest()
    gps = labels([("a", 0, 0, 1), ("a", 0, 1, 1), ("b", 100, 1, 1)])
    region = labels([("a", 0, 1, 2), ("a", 100, 0, 2)])
    manual = labels([("a", 0, 1, 3), ("b", 100, 1, 1)])
    df, stats = merge_labels(
        pts, {"auto_gps": gps, "region": region, "manual": manual}, MergeLabelsParams()
    )
    assert df.height == pts.height
    assert df.select("recording", "stamp_ns", "point").is_duplicated().sum() == 0
    assert df["recording"].to_list() == ["a"] * 6 + ["b"] * 6  # sorted by key
    got = {
        (r, s, p): (lab, src)
        for r, s, p, lab, src in df.select(
            "recording", "stamp_ns", "point", "label", "label_source"
        ).iter_rows()
    }
    assert got[("a", 0, 0)] == (1, "auto_gps")
    assert got[("a", 0, 1)] == (3, "manual")  # manual beats auto_gps and region
    assert got[("a", 100, 0)] == (2, "region")
    assert got[("a", 200, 1)] == (0, "default")
    assert got[("b", 100, 1)] == (1, "manual")
    assert stats["conflicts"] == {
        "auto_gps|region": 1,
        "auto_gps|manual": 1,
        "region|manual": 1,
        "auto_gps|manual_box": 0,
        "region|manual_box": 0,
        "manual|manual_box": 0,
    }
    assert stats["agreements"]["auto_gps|manual"] == 1

    # a box (manual_box) beats the per-point manual label by default
    boxed = labels([("a", 0, 1, 4)])
    df_b, stats_b = merge_labels(
        pts, {"auto_gps": gps, "manual": manual, "manual_box": boxed}, MergeLabelsParams()
    )
    got_b = dict(zip(zip(df_b["recording"], df_b["stamp_ns"], df_b["point"]), df_b["label"]))
    assert got_b[("a", 0, 1)] == 4 and stats_b["conflicts"]["manual|manual_box"] == 1
    src_b = df_b.filter((pl.col("recording") == "a") & (pl.col("stamp_ns") == 0))
    assert src_b["label_source"].to_list() == ["auto_gps", "manual_box"]

    # region before auto_gps; manual left out -> not used, its labels counted
    df2, stats2 = merge_labels(
        pts,
        {"auto_gps": gps, "region": region, "manual": manual},
        MergeLabelsParams(precedence=["region", "auto_gps"]),
    )
    got2 = dict(zip(zip(df2["recording"], df2["stamp_ns"], df2["point"]), df2["label"]))
    assert got2[("a", 0, 1)] == 2 and got2[("b", 100, 1)] == 1
    assert stats2["labels_of_unused_sources"] == {"manual": 2, "manual_box": 0}


def test_dataset_and_quality_reports():
    pts = ingest()
    gps = labels([("a", 0, 0, 1), ("a", 0, 1, 1)])
    truth = labels(
        [(r, s, p, 0) for r, s, p in pts.select("recording", "stamp_ns", "point").iter_rows()]
    )
    truth = truth.with_columns(
        pl.when((pl.col("recording") == "a") & (pl.col("stamp_ns") == 0))
        .then(pl.lit(1, pl.Int8))
        .when((pl.col("recording") == "a") & (pl.col("stamp_ns") == 100))
        .then(pl.lit(1, pl.Int8))
        .otherwise(pl.col("label"))
        .alias("truth")
    ).drop("label")
    df, stats = merge_labels(pts, {"auto_gps": gps}, MergeLabelsParams(), truth)
    ds = label_report.dataset_summary(df)
    assert ds["total"]["returns"] == 12
    assert ds["total"]["classes"]["m300"] == {"id": 1, "returns": 2, "percent": 16.67}
    assert ds["recordings"]["b"]["classes"]["ground"]["returns"] == 6
    assert ds["label_sources"] == {
        "default": 10,
        "auto_gps": 2,
        "region": 0,
        "manual": 0,
        "manual_box": 0,
    }
    md = label_report.dataset_markdown({**ds, **stats})
    assert "| DJI M300 RTK | 1 | 2 | 16.67 |" in md and "| b | 6 | 6 (100.0 %) |" in md
    assert "| Airplane | 2 | not present | - |" in md  # a class the campaign lacks
    q = label_report.quality_summary(df)
    assert q["auto_gps"]["m300"]["precision"] == 1.0
    assert q["auto_gps"]["m300"]["recall"] == 0.5
    assert q["final"]["accuracy"] == round(10 / 12, 5)
    assert q["confusion"]["rows_truth_cols_final"][1][:2] == [2, 2]
    json.dumps(q)  # serialisable as a DVC metric
    assert "auto_gps | m300" in label_report.quality_markdown(q)


def index_of(recs=("a",)):
    return KeyIndex(
        ingest(recs).sort("recording", "stamp_ns", "point").select("recording", "stamp_ns", "point")
    )


def write_labels(tmp_path, name, text):
    (tmp_path / "labels").mkdir(exist_ok=True)
    (tmp_path / "labels" / name).write_text(text)


def test_key_index_rows():
    idx = index_of(("a", "b"))
    other = pl.DataFrame(
        {
            "recording": ["b", "a", "a", "zz", "a"],
            "stamp_ns": [0, 200, 999, 0, 100],
            "point": [1, 0, 0, 0, 5],
        }
    )
    assert idx.rows(other).tolist() == [7, 4, -1, -1, -1]


def test_manual_labels_valid_file_dedupes_same_class():
    raw = pl.DataFrame(
        {
            "stamp_ns": ["0", "0", "100"],
            "point": ["1", "1", "0"],
            "label": ["mini", "mini", "infrastructure"],
        }
    )
    df, s = parse_manual_labels(raw, "a", "labels/a.csv")
    assert df["label"].to_list() == [3, 4] and s["duplicate_rows_same_class"] == 1


def test_manual_unknown_class_names_file_and_lines():
    raw = pl.DataFrame(
        {
            "stamp_ns": ["0", "0", "100"],
            "point": ["0", "1", "0"],
            "label": ["mini", "drone", "tree"],
        }
    )
    with pytest.raises(
        LabelFileError, match=r"labels/a\.csv: line\(s\) 3, 4: unknown class.*'drone'"
    ):
        parse_manual_labels(raw, "a", "labels/a.csv")


def test_manual_key_matching_no_return(tmp_path):
    write_labels(tmp_path, "a.csv", "stamp_ns,point,label\n0,0,mini\n999,0,mini\n100,7,mini\n")
    with pytest.raises(
        LabelFileError,
        match=r"a\.csv: line\(s\) 3, 4: key\(s\) match no ingested "
        r"return.*stamp_ns=999, point=0",
    ):
        load_manual_labels(tmp_path, index_of())


def test_manual_point_labelled_twice_with_different_classes():
    raw = pl.DataFrame(
        {
            "stamp_ns": ["0", "100", "0"],
            "point": ["1", "0", "1"],
            "label": ["mini", "mini", "ground"],
        }
    )
    with pytest.raises(
        LabelFileError,
        match=r"a\.csv: line\(s\) 2, 4: the same point is labelled "
        r"with different classes",
    ):
        parse_manual_labels(raw, "a", "labels/a.csv")


def test_manual_non_integer_and_missing_column():
    with pytest.raises(LabelFileError, match=r"line\(s\) 2: stamp_ns and point must be integers"):
        parse_manual_labels(
            pl.DataFrame({"stamp_ns": ["x"], "point": ["0"], "label": ["mini"]}),
            "a",
            "labels/a.csv",
        )
    with pytest.raises(LabelFileError, match=r"missing column\(s\) \['label'\]"):
        parse_manual_labels(pl.DataFrame({"stamp_ns": ["0"], "point": ["0"]}), "a", "l.csv")


def test_load_manual_labels_from_folder(tmp_path):
    write_labels(tmp_path, "b.csv", "stamp_ns,point,label\n100,1,mini\n0,0,ground\n")
    df, stats = load_manual_labels(tmp_path, index_of(("a", "b")))
    assert df.select("recording", "stamp_ns", "point", "label").rows() == [
        ("b", 0, 0, 0),
        ("b", 100, 1, 3),
    ]
    assert df["row"].to_list() == [6, 9]
    assert stats["b"]["labelled"] == 2
    write_labels(tmp_path, "zzz.csv", "stamp_ns,point,label\n0,0,mini\n")
    with pytest.raises(
        LabelFileError, match=r"zzz\.csv: line\(s\) 2\.\.2: no ingested recording named 'zzz'"
    ):
        load_manual_labels(tmp_path, index_of(("a", "b")))


def test_load_truth(tmp_path):
    assert load_truth(tmp_path) is None
    (tmp_path / "truth").mkdir()
    pl.DataFrame(
        {
            "stamp_ns": [0, 1, 2, 3],
            "point": pl.Series([0, 1, 2, 3], dtype=pl.Int32),
            "label": ["airplane", "ground", "ground", "ground"],
            "object": ["airplane", "ground", "ghost-multipath-m300", "ghost-sidelobe"],
        }
    ).write_parquet(tmp_path / "truth" / "a.parquet")
    # the last column: the ghost kind of the simulator's truth (GHOST_KINDS index + 1)
    assert load_truth(tmp_path).rows() == [
        ("a", 0, 0, 2, 0),
        ("a", 1, 1, 0, 0),
        ("a", 2, 2, 0, 1),
        ("a", 3, 3, 0, 2),
    ]


def test_attach_positions_aligned_and_shuffled():
    pts = ingest().sort("recording", "stamp_ns", "point")
    sync = pts.select("recording", "stamp_ns", "point").with_columns(
        e=pl.Series(np.arange(12, dtype=np.float64)), n=pl.lit(1.0), u=pl.lit(2.0)
    )
    same = attach_positions(pts, sync)
    assert same["e"].to_list() == list(range(12))
    # shuffled and one row missing: matched by key, the missing return gets null
    partial = sync.reverse().filter(pl.col("e") != 5.0)
    got = attach_positions(pts, partial)
    assert got["e"].to_list() == [0, 1, 2, 3, 4, None, 6, 7, 8, 9, 10, 11]
    with pytest.raises(LabelFileError, match="match no ingested return"):
        attach_positions(pts, sync.with_columns(pl.lit(777, pl.Int64).alias("stamp_ns")))


def test_quality_report_counts_ghosts_by_the_label_they_got():
    from pipeline.core.labelling import label_report

    df = pl.DataFrame(
        {
            "truth": pl.Series([0, 0, 0, 1], dtype=pl.Int8),
            "label": pl.Series([0, 1, 0, 1], dtype=pl.Int8),
            "truth_ghost": pl.Series([1, 1, 2, 0], dtype=pl.Int8),
            **{f"label_{s}": pl.Series([None] * 4, dtype=pl.Int8) for s in label_report.LABELLERS},
        }
    )
    direct = label_report.quality_summary(df)["ghosts"]
    summed = label_report.quality_from_counts(label_report.quality_counts(df))["ghosts"]
    assert direct == summed
    # a multipath image inside the M300's gate got m300; the others ground
    assert direct["multipath"]["returns"] == 2 and direct["multipath"]["labelled_m300"] == 1
    assert direct["sidelobe"] == {"returns": 1, "labelled_ground": 1} | {
        f"labelled_{c}": 0 for c in ("m300", "airplane", "mini", "infrastructure")
    }
    assert "## Ghosts" in label_report.quality_markdown(direct and label_report.quality_summary(df))
