"""Other airfields (simulate.site): generated layouts, their frames, and a campaign at one."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.path import Path as PolygonPath

from pipeline.core.base.geo import geodetic_to_enu
from pipeline.core.base.params import ParamsError, SimulateParams, load_params
from pipeline.core.simulator import scenario as sc
from pipeline.core.simulator import site as st
from pipeline.core.simulator.simulation import region_features, simulate


def test_site_zero_is_strathaven_and_every_other_number_another_airfield():
    assert st.site_for_number(0) is st.STRATHAVEN
    assert st.STRATHAVEN.airfield == st.STRATHAVEN_AIRFIELD
    sites = [st.site_for_number(n) for n in (1, 2, 3)]
    assert st._generate.__wrapped__(2) == sites[1]  # drawn from the number alone
    headings = {s.runway_heading_deg for s in sites} | {90.0}
    stations = {s.ground_station for s in sites} | {st.STRATHAVEN.ground_station}
    assert len(headings) == 4 and len(stations) == 4
    hangars = {(o.e, o.n) for s in sites for o in s.airfield if o.name.startswith("hangar")} | {
        (60.0, 95.0)
    }
    assert len(hangars) >= 4
    for s in sites:
        assert s.name == f"site{s.number}-sim"
        assert {o.kind for o in s.airfield} >= {"box", "pole", "line"}
        assert {v.kind for v in s.vegetation} == {"tree", "hedge"}
        assert len(s.parking_bays) >= 3


@pytest.mark.parametrize("number", [0, 1, 4, 7])
def test_runway_frame_round_trips_and_terrain_is_zero_at_the_ground_station(number):
    s = st.site_for_number(number)
    rng = np.random.default_rng(number)
    e, n = rng.uniform(-500, 500, (2, 100))
    a, c = s.to_runway(e, n)
    e2, n2 = s.to_enu(a, c)
    np.testing.assert_allclose(np.c_[e2, n2], np.c_[e, n], atol=1e-9)
    assert abs(float(s.terrain_u(0.0, 0.0))) < 1e-12
    u = s.terrain_u(e, n)
    assert np.isfinite(u).all() and np.abs(u).max() < 30.0


def test_the_ground_station_stands_anywhere_on_a_generated_field():
    assert st.STRATHAVEN.station_runway_m == (0.0, 0.0)
    sites = [st.site_for_number(n) for n in range(1, 41)]
    along, across = np.array([s.station_runway_m for s in sites]).T
    assert (np.abs(along) <= 200.0).all() and ((across >= -60.0) & (across <= 120.0)).all()
    assert np.ptp(along) > 200.0 and np.ptp(across) > 90.0
    # the station keeps clear of the runway, and the frame faces either way
    assert all(abs(s.station_runway_m[1] - s.runway_across_m) > 50.0 for s in sites)
    headings = np.array([s.runway_heading_deg for s in sites])
    assert (headings >= 180.0).any() and (headings < 180.0).any()
    # the ground station is the ENU origin: its place in the runway frame maps to (0, 0)
    for s in sites[:5]:
        e, n = s.to_enu(*s.station_runway_m)
        assert abs(float(e)) < 1e-9 and abs(float(n)) < 1e-9


@pytest.mark.parametrize("number", [1, 2, 3, 5])
def test_generated_buildings_stay_off_the_runway_and_apart(number):
    s = st.site_for_number(number)
    boxes = [o for o in s.airfield if o.kind == "box"]
    a, c = s.to_runway([o.e for o in boxes], [o.n for o in boxes])
    assert (np.abs(c - s.runway_across_m) > 45.0).all()
    xy = np.c_[a, c]
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    reach = np.array([0.55 * o.size[0] if o.size[0] > 10 else 3.5 for o in boxes])
    np.fill_diagonal(d, np.inf)
    assert (d > reach[:, None] + reach[None, :]).all()
    e, n, *_ = st.infra_scatterers(s)
    assert e.size > 100 and not s.on_runway(e, n).all()


@pytest.mark.parametrize("number", [0, 2, 6])
def test_the_circuit_region_holds_the_airplane_passes_at_every_site(number):
    s = st.site_for_number(number)
    ring = np.array(region_features(s)[0]["geometry"]["coordinates"][0])
    pe, pn, _ = geodetic_to_enu(ring[:, 1], ring[:, 0], np.zeros(len(ring)), s.ground_station)
    region = PolygonPath(np.c_[pe, pn])
    rng = np.random.default_rng(number)
    for direction in (1, -1):
        wps, _ = sc.airplane_pass(s, rng, 0.0, direction)
        touchdown_and_roll = np.array([w[1:3] for w in wps[1:3]])
        assert region.contains_points(touchdown_and_roll).all()
        assert s.on_runway(*touchdown_and_roll.T).any()
        heading = wps[1][4]
        assert heading == pytest.approx(
            (s.runway_heading_deg + (180 if direction > 0 else 0)) % 360
        )


def test_the_site_parameter_is_validated(tmp_path):
    assert SimulateParams().site == 0
    assert SimulateParams(site=12).site == 12
    bad = tmp_path / "params.yaml"
    bad.write_text("simulate:\n  site: -1\n")
    with pytest.raises(ParamsError, match="simulate.site"):
        load_params(bad)


def test_a_campaign_at_another_site_is_written_at_that_site(tmp_path):
    p = SimulateParams(profile="tiny", site=3, duration_scale=0.3)
    out = tmp_path / "sim"
    rep = simulate(p, out, progress=False)
    assert rep["site"] == 3 and rep["site_name"] == "site3-sim"
    camp = (out / "campaign.yaml").read_text()
    lat, lon, alt = st.site_for_number(3).ground_station
    assert "site3-sim" in camp and f"{lat}" in camp and f"{lon}" in camp
    assert sorted(r["recording"] for r in rep["recordings"]) == ["tiny01_mixed", "tiny02_circuit"]
    home = simulate(
        SimulateParams(profile="tiny", duration_scale=0.3), tmp_path / "home", progress=False
    )
    assert [r["duration_s"] for r in rep["recordings"]] == [
        r["duration_s"] for r in home["recordings"]
    ]
    # the same flights' random draws, another world: the returns differ
    assert rep["returns"] != home["returns"]
    saved = json.loads((out / "simulation.json").read_text())
    assert saved["site"] == 3
