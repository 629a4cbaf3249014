"""Label CSVs and GeoJSON regions as users' tools write them."""

from __future__ import annotations

import json

import pytest

from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.inputs.label_files import (
    LabelFileError,
    RegionError,
    load_regions,
    parse_manual_labels,
    read_label_csv,
)

SQUARE = [[-4.11, 55.67], [-4.09, 55.67], [-4.09, 55.69], [-4.11, 55.69], [-4.11, 55.67]]


def _labels(tmp_path, text, name="rec.csv", bom=False):
    p = tmp_path / name
    p.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return parse_manual_labels(read_label_csv(p), "rec", str(p))


def test_header_with_spaces_after_commas(tmp_path):
    df, stats = _labels(tmp_path, "stamp_ns, point, label\n100, 0, mini\n100, 1, ground\n")
    assert df["point"].to_list() == [0, 1] and stats["labelled"] == 2


def test_utf8_bom_is_accepted(tmp_path):
    df, _ = _labels(tmp_path, "stamp_ns,point,label\n100,0,mini\n", bom=True)
    assert df["label"].to_list() == [CLASS_IDS["mini"]]


def test_class_names_any_case(tmp_path):
    df, _ = _labels(tmp_path, "stamp_ns,point,label\n1,0,Mini\n1,1,AIRPLANE\n1,2, Ground \n")
    assert df["label"].to_list() == [CLASS_IDS["mini"], CLASS_IDS["airplane"], 0]


def test_unknown_class_lists_accepted_names(tmp_path):
    with pytest.raises(
        LabelFileError,
        match=r"rec\.csv: line\(s\) 3: unknown class name\(s\) \['drone'\]; expected one of "
        r"\['ground', 'm300', 'airplane', 'mini', 'infrastructure'\] \(any case\)",
    ):
        _labels(tmp_path, "stamp_ns,point,label\n1,0,mini\n1,1,drone\n")


def test_class_ids_instead_of_names_get_a_hint(tmp_path):
    with pytest.raises(LabelFileError, match=r"labels are class names, not ids: \{0: 'ground'"):
        _labels(tmp_path, "stamp_ns,point,label\n1,0,3\n")


def test_missing_column_shows_the_header_found(tmp_path):
    with pytest.raises(
        LabelFileError,
        match=r"missing column\(s\) \['point', 'label'\].*header found: \['stamp_ns', 'pt'",
    ):
        _labels(tmp_path, "stamp_ns,pt,class\n1,0,mini\n")


def _feature(**props):
    return {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [SQUARE]},
        "properties": {"label": "airplane", "min_height_m": 20, "max_height_m": 200, **props},
    }


def _regions(tmp_path, doc):
    (tmp_path / "regions").mkdir(exist_ok=True)
    (tmp_path / "regions/r.geojson").write_text(json.dumps(doc))
    return load_regions(tmp_path)


def test_single_feature_is_a_one_feature_collection(tmp_path):
    regions = _regions(tmp_path, _feature())
    assert len(regions) == 1 and regions[0].label == CLASS_IDS["airplane"]
    assert regions[0].source.endswith("r.geojson#0")


def test_region_label_any_case(tmp_path):
    assert _regions(tmp_path, _feature(label="Airplane"))[0].label == CLASS_IDS["airplane"]


def test_numbers_as_strings_rejected_with_a_hint(tmp_path):
    with pytest.raises(
        RegionError,
        match=r"r\.geojson: feature 0: property `min_height_m` is the string '20'; write it as "
        r"a JSON number, without quotes",
    ):
        _regions(tmp_path, _feature(min_height_m="20"))


def test_not_geojson_says_what_it_got(tmp_path):
    with pytest.raises(
        RegionError, match=r"expected a GeoJSON FeatureCollection \(or one Feature\)"
    ):
        _regions(tmp_path, {"type": "Polygon", "coordinates": [SQUARE]})
