import json

import numpy as np
import polars as pl
import pytest

from pipeline.core.base.geo import enu_to_geodetic
from pipeline.core.labelling.label_region import (
    RegionError,
    label_region,
    load_regions,
    parse_regions,
)

ORIGIN = (55.6806, -4.1040, 190.0)
T0 = 1_781_438_400_000_000_000  # 2026-06-14T12:00:00Z


def square_lonlat(e0, n0, e1, n1):
    e = np.array([e0, e1, e1, e0, e0], float)
    n = np.array([n0, n0, n1, n1, n0], float)
    lat, lon, _ = enu_to_geodetic(e, n, np.zeros(5), ORIGIN)
    return [[float(a), float(b)] for a, b in zip(lon, lat)]


def feature(ring, label="airplane", lo=20.0, hi=200.0, **extra):
    return {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [ring]},
        "properties": {"label": label, "min_height_m": lo, "max_height_m": hi, **extra},
    }


def fc(*features):
    return {"type": "FeatureCollection", "features": list(features)}


def points(rows):
    e, n, u, dop, dt_s = (np.array(c, float) for c in zip(*rows))
    k = len(rows)
    return pl.DataFrame(
        {
            "recording": ["r"] * k,
            "stamp_ns": np.arange(k, dtype=np.int64),
            "point": np.zeros(k, np.int32),
            "t_utc_ns": (T0 + dt_s * 1e9).astype(np.int64),
            "e": e.astype(np.float32),
            "n": n.astype(np.float32),
            "u": u.astype(np.float32),
            "doppler": dop.astype(np.float32),
        }
    )


def test_inside_polygon_and_height_band():
    regions = parse_regions(fc(feature(square_lonlat(100, 100, 300, 300))), "a.geojson")
    df = points(
        [
            (200, 200, 50, 0, 0),  # inside
            (99, 200, 50, 0, 0),  # just west of the polygon
            (200, 301, 50, 0, 0),  # just north
            (200, 200, 10, 0, 0),  # below min_height_m
            (200, 200, 250, 0, 0),  # above max_height_m
            (101, 299, 21, 0, 0),  # inside near a corner, just above the floor
        ]
    )
    out, stats = label_region(df, regions, ORIGIN)
    assert out["stamp_ns"].to_list() == [0, 5]
    assert out["label"].to_list() == [2, 2] and out["label"].dtype == pl.Int8
    assert stats["labelled"] == 2


def test_height_is_relative_to_ground_station_altitude_not_tangent_plane():
    # 3 km away the tangent plane lies ~0.7 m below the ground station's altitude surface
    ring = square_lonlat(2900, -100, 3100, 100)
    regions = parse_regions(fc(feature(ring, lo=0.0, hi=10.0)), "a.geojson")
    df = points([(3000, 0, -0.4, 0, 0), (3000, 0, 9.0, 0, 0)])
    out, _ = label_region(df, regions, ORIGIN)
    assert out["stamp_ns"].to_list() == [0, 1]


def test_doppler_and_time_window():
    ring = square_lonlat(0, 0, 100, 100)
    f = feature(
        ring,
        min_abs_doppler_mps=5.0,
        start_utc="2026-06-14T12:00:10Z",
        end_utc="2026-06-14T12:00:20.5Z",
    )
    regions = parse_regions(fc(f), "a.geojson")
    df = points(
        [
            (50, 50, 50, -6.0, 15),  # moving (approaching), in time
            (50, 50, 50, 2.0, 15),  # too slow
            (50, 50, 50, 6.0, 5),  # before start
            (50, 50, 50, 6.0, 20.4),  # in time
            (50, 50, 50, 6.0, 21),  # after end
        ]
    )
    out, _ = label_region(df, regions, ORIGIN)
    assert out["stamp_ns"].to_list() == [0, 3]


def test_overlapping_features_first_wins_and_counted():
    ring = square_lonlat(0, 0, 100, 100)
    regions = parse_regions(
        fc(feature(ring, "airplane"), feature(ring, "infrastructure")), "a.geojson"
    )
    out, stats = label_region(points([(50, 50, 50, 0, 0)]), regions, ORIGIN)
    assert out["label"].to_list() == [2]
    assert stats["in_several_regions"] == 1


def test_null_positions_are_not_labelled():
    regions = parse_regions(fc(feature(square_lonlat(0, 0, 100, 100))), "a.geojson")
    df = points([(50, 50, 50, 0, 0), (50, 50, 50, 0, 0)]).with_columns(
        pl.when(pl.col("stamp_ns") == 1).then(None).otherwise(pl.col("e")).alias("e")
    )
    out, stats = label_region(df, regions, ORIGIN)
    assert out["stamp_ns"].to_list() == [0] and stats["returns_without_position"] == 1


def test_invalid_polygon_names_file_and_feature():
    good = feature(square_lonlat(0, 0, 100, 100))
    bowtie = feature(
        [[-4.10, 55.68], [-4.09, 55.69], [-4.10, 55.69], [-4.09, 55.68], [-4.10, 55.68]]
    )
    with pytest.raises(RegionError, match=r"regions/bad\.geojson: feature 1: invalid polygon"):
        parse_regions(fc(good, bowtie), "regions/bad.geojson")
    point = {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [-4.1, 55.68]},
        "properties": {"label": "airplane", "min_height_m": 0, "max_height_m": 1},
    }
    with pytest.raises(RegionError, match=r"bad\.geojson: feature 0: geometry must be a Polygon"):
        parse_regions(fc(point), "regions/bad.geojson")
    open_ring = feature([[-4.10, 55.68], [-4.09, 55.69]])
    with pytest.raises(RegionError, match=r"feature 0"):
        parse_regions(fc(open_ring), "regions/bad.geojson")


def test_min_height_above_max_names_file_and_feature():
    ring = square_lonlat(0, 0, 100, 100)
    with pytest.raises(
        RegionError, match=r"c\.geojson: feature 2: min_height_m \(300.0\) > max_height_m"
    ):
        parse_regions(fc(feature(ring), feature(ring), feature(ring, lo=300, hi=100)), "c.geojson")


def test_other_bad_properties():
    ring = square_lonlat(0, 0, 100, 100)
    with pytest.raises(RegionError, match="feature 0: `label` 'plane'"):
        parse_regions(fc(feature(ring, label="plane")), "x.geojson")
    with pytest.raises(RegionError, match="feature 0: `start_utc`"):
        parse_regions(fc(feature(ring, start_utc="yesterday")), "x.geojson")
    bad = feature(ring)
    del bad["properties"]["max_height_m"]
    with pytest.raises(RegionError, match="feature 0: property `max_height_m` is required"):
        parse_regions(fc(bad), "x.geojson")


def test_load_regions_reads_every_file_in_name_order(tmp_path):
    (tmp_path / "regions").mkdir()
    ring = square_lonlat(0, 0, 100, 100)
    (tmp_path / "regions" / "b.geojson").write_text(json.dumps(fc(feature(ring, "infrastructure"))))
    (tmp_path / "regions" / "a.geojson").write_text(json.dumps(fc(feature(ring, "airplane"))))
    regions = load_regions(tmp_path)
    assert [r.label for r in regions] == [2, 4]
    assert regions[0].source.endswith("a.geojson#0")
    assert load_regions(tmp_path / "nothing") == []
