"""The airfields a simulated campaign flies at: terrain, runway, buildings, vegetation, vehicles.

Site 0 is Strathaven, laid out by hand like the paper's airfield; every other site number
draws another airfield from that number (`simulate.site`, docs/SIMULATOR.md "Other
airfields"): its ground station, terrain relief and texture, runway heading, length and
offset, buildings (footprints, heights, positions), masts and fences, trees and hedges, car
parks, and where the host hovers and flies. A generated layout is drawn in its runway frame
(`along` the runway's heading, `across` to its left; Strathaven's ground station at its
origin, a generated field's anywhere on the field), the frame in which Strathaven's layout and the
profiles' host spots are written (its runway runs east:
along = east, across = north), and turned into ENU once, here.

Positions are local ENU metres about the site's ground station (pipeline.core.base.geo); the
terrain is 0 m at the ground station, the altitude datum of the derived `height` input.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from functools import lru_cache
from math import gamma

import numpy as np

# ---------------------------------------------------------------------------------------------
# Static objects


@dataclass(frozen=True)
class InfraObject:
    name: str
    kind: str  # box | pole | line
    e: float
    n: float
    size: tuple[
        float, float, float
    ]  # box: (l along heading, w, h); pole: (radius, 0, h); line: (length, 0, h)
    heading_deg: float = 0.0  # box/line orientation, compass
    rcs_db: float = -12.0  # per scatterer
    spacing_m: float = 3.0


# Vegetation: natural static clutter, labelled ground (docs/SIMULATOR.md). tree: a crown of
# radius r on a trunk (e, n, (r, 0, crown-centre height)); hedge: a line (e, n, (length,
# width, height), heading).
@dataclass(frozen=True)
class Vegetation:
    name: str
    kind: str  # tree | hedge
    e: float
    n: float
    size: tuple[float, float, float]
    heading_deg: float = 0.0
    rcs_db: float = -21.0  # per scatterer
    density_m2: float = 0.3  # scatterers per m2 of crown / hedge face


# ---------------------------------------------------------------------------------------------
# Strathaven (site 0)

STRATHAVEN_AIRFIELD: tuple[InfraObject, ...] = (
    InfraObject("hangar-1", "box", 60.0, 95.0, (30.0, 20.0, 7.0), 90.0, -25.0, 3.0),
    InfraObject("hangar-2", "box", 112.0, 78.0, (24.0, 16.0, 6.0), 95.0, -25.0, 3.0),
    InfraObject("clubhouse", "box", -45.0, 72.0, (18.0, 10.0, 4.5), 80.0, -29.0, 3.0),
    InfraObject("control-hut", "box", 5.0, 28.0, (5.0, 4.0, 3.0), 0.0, -27.0, 1.5),
    InfraObject("fuel-tank", "pole", 85.0, 42.0, (1.5, 0.0, 3.2), 0.0, -30.0, 0.8),
    InfraObject("mast-1", "pole", -12.0, 118.0, (0.15, 0.0, 18.0), 0.0, -28.0, 1.0),
    InfraObject("mast-2", "pole", 150.0, 22.0, (0.12, 0.0, 12.0), 0.0, -28.0, 1.0),
    InfraObject("weather-station", "pole", 18.0, 6.0, (0.3, 0.0, 3.0), 0.0, -26.0, 0.5),
    InfraObject("windsock", "pole", -190.0, -108.0, (0.1, 0.0, 6.0), 0.0, -27.0, 0.7),
    InfraObject("fence-1", "line", 10.0, 48.0, (260.0, 0.0, 1.4), 90.0, -26.0, 3.0),
    InfraObject("fence-2", "line", 0.0, -108.0, (520.0, 0.0, 1.2), 90.0, -27.0, 5.0),
    InfraObject("fence-3", "line", -240.0, 60.0, (200.0, 0.0, 1.3), 0.0, -27.0, 4.0),
)

STRATHAVEN_VEGETATION: tuple[Vegetation, ...] = (
    Vegetation("hedge-north", "hedge", 0.0, 128.0, (300.0, 1.5, 2.2), 90.0),
    Vegetation("hedge-west", "hedge", -178.0, 140.0, (120.0, 1.5, 2.5), 0.0),
    Vegetation("hedge-south", "hedge", 40.0, -175.0, (420.0, 1.2, 1.8), 90.0),
    Vegetation("tree-1", "tree", -75.0, 95.0, (3.5, 0.0, 6.0)),
    Vegetation("tree-2", "tree", -88.0, 88.0, (4.0, 0.0, 7.0)),
    Vegetation("tree-3", "tree", 25.0, 120.0, (3.0, 0.0, 5.5)),
    Vegetation("tree-4", "tree", 105.0, 122.0, (4.5, 0.0, 8.0)),
    Vegetation("tree-5", "tree", -130.0, 150.0, (5.0, 0.0, 9.0)),
    Vegetation("tree-6", "tree", -150.0, 118.0, (4.0, 0.0, 7.5)),
    Vegetation("tree-7", "tree", 175.0, 48.0, (3.5, 0.0, 6.5)),
    Vegetation("tree-8", "tree", 190.0, 75.0, (4.0, 0.0, 7.0)),
    Vegetation("tree-9", "tree", -140.0, -60.0, (3.0, 0.0, 5.0)),
)

# Parked vehicles: man-made, static while the radar sees them, so infrastructure (the paper's
# man-made airfield objects, docs/SIMULATOR.md); which bays are taken changes from recording
# to recording. Bays: (e, n, heading) of the car park by the clubhouse and of the apron.
STRATHAVEN_PARKING_BAYS: tuple[tuple[float, float, float], ...] = tuple(
    [(-30.0 + 3.0 * i, 58.0, 0.0) for i in range(8)]
    + [(80.0 + 3.2 * i, 66.0, 0.0) for i in range(5)]
    + [(-135.0, 50.0 - 5.5 * i, 90.0) for i in range(4)]
)
PARKING_OCCUPANCY = 0.6

# Persistent ground clutter (docs/SIMULATOR.md): the terrain is a field of clutter cells, one
# per 1 / DISCRETE_CELL_DENSITY_M2 square metres, each with a Weibull-distributed power
# (shape DISCRETE_WEIBULL_SHAPE on power, i.e. 2x that on amplitude, unit mean). The cells of
# the distribution's tail (power above DISCRETE_TAIL_POWER times the mean: tussocks, stones,
# drain covers, ruts, runway lights) are the discrete scatterers the radar re-detects frame
# after frame; the rest of the distribution is the diffuse clutter (radar.Radar.ground).
DISCRETE_CELL_DENSITY_M2 = 0.25
DISCRETE_WEIBULL_SHAPE = 0.6
DISCRETE_TAIL_POWER = 4.0
DISCRETE_CELL_M = 40.0  # the lookup grid the radar culls by (not a physical scale)
DISCRETE_EXTENT_M = ((-720.0, 720.0), (-600.0, 600.0))  # e, n: where the ground is modelled

RUNWAY_STRIP_HALF_WIDTH_M = 12.0  # the mown strip / tarmac either side of the centreline


# ---------------------------------------------------------------------------------------------
# A site


@dataclass(frozen=True)
class Site:
    """One airfield. Field values are Strathaven's; `site_for_number(n)` draws the others."""

    number: int = 0
    name: str = "strathaven-sim"
    ground_station: tuple[float, float, float] = (55.6806, -4.1040, 190.0)  # lat, lon, alt MSL
    # Runway: compass heading of its `along` axis, centreline `across` offset (m, left of
    # `along` from the runway frame's origin) and half length (m).
    runway_heading_deg: float = 90.0
    runway_across_m: float = -140.0
    runway_half_m: float = 330.0
    # Relief u(e, n) = a_e (sin(e / w_e + p_e) - sin p_e) + a_n (cos(n / w_n + p_n) - cos p_n)
    #   + s_e e + s_n n + a hill (height, e, n, sigma), minus its value at the ground station.
    relief: tuple[float, float, float, float, float, float, float, float] = (
        0.6,
        90.0,
        0.0,
        0.5,
        70.0,
        0.0,
        0.003,
        -0.002,
    )
    hill: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    # Phases of the ground's reflectivity texture (grass, tracks, tarmac patches).
    texture_phase: tuple[float, float, float, float] = (0.7, -0.3, 0.0, 0.0)
    airfield: tuple[InfraObject, ...] = STRATHAVEN_AIRFIELD
    vegetation: tuple[Vegetation, ...] = STRATHAVEN_VEGETATION
    parking_bays: tuple[tuple[float, float, float], ...] = STRATHAVEN_PARKING_BAYS
    # Where the profiles' host spots (written in the runway frame) move at this site: each
    # recording's spots by its own offset of up to spot_shift_m and turn of up to
    # spot_turn_deg (0 at Strathaven).
    spot_shift_m: float = 0.0
    spot_turn_deg: float = 0.0
    # Where the ground station (the ENU origin) stands in the runway frame (along, across).
    # A team sets its base station up wherever it likes, so at other airfields the layout and
    # the flights do not sit where Strathaven's do relative to it (0, 0 at Strathaven).
    station_runway_m: tuple[float, float] = (0.0, 0.0)
    # Seeds of the fixed scatterers (ground discretes, each scatterer's reflectivity).
    discrete_seed: int = 20240615
    infra_seed: int = 20240614
    vegetation_seed: int = 20240616

    # -- frames ---------------------------------------------------------------------------

    def _axes(self) -> tuple[float, float]:
        # rounded so that a runway along a cardinal direction is an exact swap of axes
        h = np.radians(self.runway_heading_deg)
        return round(float(np.sin(h)), 12), round(float(np.cos(h)), 12)

    def to_enu(self, along, across):
        """Runway-frame positions -> ENU (e, n) about the ground station."""
        s, c = self._axes()
        sa, sc = self.station_runway_m
        along = np.asarray(along, np.float64) - sa
        across = np.asarray(across, np.float64) - sc
        return along * s - across * c, along * c + across * s

    def to_runway(self, e, n):
        """ENU (e, n) about the ground station -> runway frame (along, across)."""
        s, c = self._axes()
        sa, sc = self.station_runway_m
        e = np.asarray(e, np.float64)
        n = np.asarray(n, np.float64)
        return e * s + n * c + sa, n * s - e * c + sc

    def turn_deg(self) -> float:
        """Compass turn from the runway frame to ENU (0 at Strathaven, whose runway runs east)."""
        return self.runway_heading_deg - 90.0

    def on_runway(self, e, n):
        """Whether ENU points lie on the runway's strip (its centreline +-12 m, its length)."""
        along, across = self.to_runway(e, n)
        return (np.abs(across - self.runway_across_m) < RUNWAY_STRIP_HALF_WIDTH_M) & (
            np.abs(along) < self.runway_half_m
        )

    # -- the ground -----------------------------------------------------------------------

    def terrain_u(self, e, n):
        """Terrain height (m, ENU up): 0 at the ground station."""
        e = np.asarray(e, np.float64)
        n = np.asarray(n, np.float64)
        a_e, w_e, p_e, a_n, w_n, p_n, s_e, s_n = self.relief
        u = (
            a_e * (np.sin(e / w_e + p_e) - np.sin(p_e))
            + a_n * (np.cos(n / w_n + p_n) - np.cos(p_n))
            + s_e * e
            + s_n * n
        )
        h, he, hn, sig = self.hill
        if h:
            bump = np.exp(-((e - he) ** 2 + (n - hn) ** 2) / (2.0 * sig * sig))
            u = u + h * (bump - np.exp(-(he * he + hn * hn) / (2.0 * sig * sig)))
        return u

    def ground_texture_db(self, e, n):
        """Spatial reflectivity pattern of the ground (grass, tracks, tarmac patches), dB."""
        e = np.asarray(e, np.float64)
        n = np.asarray(n, np.float64)
        q0, q1, q2, q3 = self.texture_phase
        t = (
            3.0 * np.sin(e / 13.0 + q0) * np.cos(n / 11.0 + q1)
            + 2.5 * np.sin((e + 1.7 * n) / 29.0 + q2)
            + 1.5 * np.cos((e - n) / 7.3 + q3)
        )
        _, across = self.to_runway(e, n)
        runway = np.abs(across - self.runway_across_m) < RUNWAY_STRIP_HALF_WIDTH_M
        return t - 4.0 * runway  # the mown runway strip reflects less

    # -- where the host flies ---------------------------------------------------------------

    def spot_frame(self, key: str):
        """The move of one recording's host spots at this site: a function (e, n, yaw) of
        the runway frame -> (e, n, yaw) in ENU, the same for every spot of that recording
        (drawn from the site number and the recording's name)."""
        if self.spot_shift_m or self.spot_turn_deg:
            rng = np.random.default_rng([self.number, zlib.crc32(key.encode())])
            de, dn = (float(v) for v in rng.uniform(-self.spot_shift_m, self.spot_shift_m, 2))
            dyaw = float(rng.uniform(-self.spot_turn_deg, self.spot_turn_deg))
        else:
            de = dn = dyaw = 0.0
        turn = self.turn_deg()

        def place(e, n, yaw=0.0):
            pe, pn = self.to_enu(e + de, n + dn)
            return float(pe), float(pn), yaw + dyaw + turn

        return place


STRATHAVEN = Site()


# ---------------------------------------------------------------------------------------------
# Generated airfields


def site_for_number(number: int) -> Site:
    """The airfield of `simulate.site`: Strathaven for 0, a generated one otherwise."""
    if number == 0:
        return STRATHAVEN
    return _generate(int(number))


@lru_cache(maxsize=8)
def _generate(number: int) -> Site:
    rng = np.random.default_rng([20261224, number])
    u = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    heading = u(0.0, 180.0)
    across = -u(115.0, 185.0)
    half = u(250.0, 420.0)
    relief = (u(0.3, 2.5), u(60, 220), u(0, 6.283), u(0.3, 2.5), u(60, 220), u(0, 6.283))
    relief = (*relief, u(-0.012, 0.012), u(-0.012, 0.012))
    hill_dir, hill_r = u(0, 6.283), u(250.0, 600.0)
    hill = (u(0.0, 10.0), hill_r * np.sin(hill_dir), hill_r * np.cos(hill_dir), u(80, 220))
    base = replace(
        STRATHAVEN,
        number=number,
        name=f"site{number}-sim",
        ground_station=(
            round(u(50.5, 57.5), 5),
            round(u(-5.5, 0.5), 5),
            round(u(20.0, 300.0), 1),
        ),
        runway_heading_deg=round(heading, 3),
        runway_across_m=round(across, 2),
        runway_half_m=round(half, 1),
        relief=tuple(round(float(v), 6) for v in relief),
        hill=tuple(round(float(v), 3) for v in hill),
        texture_phase=tuple(round(u(0, 6.283), 4) for _ in range(4)),
        spot_shift_m=25.0,
        spot_turn_deg=15.0,
        discrete_seed=int(rng.integers(1 << 31)),
        infra_seed=int(rng.integers(1 << 31)),
        vegetation_seed=int(rng.integers(1 << 31)),
    )
    # Drawn from a stream of their own so that the rest of the airfield stays as it was
    # drawn: which way the runway frame faces (a runway is used both ways, and the buildings
    # may stand on either side) and where the ground station stands on the field.
    place = np.random.default_rng([20261224, number, 1])
    flip = 180.0 if place.random() < 0.5 else 0.0
    station = (
        round(float(place.uniform(-200.0, 200.0)), 2),
        round(float(place.uniform(-60.0, 120.0)), 2),
    )
    base = replace(
        base,
        runway_heading_deg=round((heading + flip) % 360.0, 3),
        station_runway_m=station,
    )
    layout = _Layout(rng, base)
    return replace(
        base,
        airfield=layout.airfield(),
        vegetation=layout.vegetation(),
        parking_bays=layout.parking(),
    )


class _Layout:
    """Draws a generated airfield's objects in its runway frame (along, across), keeping
    buildings, trees and car parks apart, and hands them back in ENU."""

    def __init__(self, rng: np.random.Generator, site_: Site):
        self.rng, self.site = rng, site_
        self.taken: list[tuple[float, float, float]] = []  # (along, across, radius)
        self.buildings: list[tuple[str, float, float, float, float, float]] = []

    def u(self, lo, hi) -> float:
        return float(self.rng.uniform(lo, hi))

    def _free(self, a, c, radius, tries_box) -> tuple[float, float] | None:
        for _ in range(60):
            if all(np.hypot(a - ta, c - tc) > radius + tr + 4.0 for ta, tc, tr in self.taken):
                if abs(c - self.site.runway_across_m) > radius + 45.0:
                    self.taken.append((a, c, radius))
                    return a, c
            a, c = self.u(*tries_box[0]), self.u(*tries_box[1])
        return None

    def _obj(self, name, kind, a, c, size, heading_rf, rcs, spacing) -> InfraObject:
        e, n = self.site.to_enu(a, c)
        heading = (heading_rf + self.site.turn_deg()) % 360.0
        return InfraObject(
            name, kind, round(float(e), 3), round(float(n), 3), size, round(heading, 3), rcs,
            spacing,
        )  # fmt: skip

    def airfield(self) -> tuple[InfraObject, ...]:
        out = []
        box = ((-120.0, 200.0), (25.0, 135.0))
        for i in range(int(self.rng.integers(1, 4))):
            size = (round(self.u(18, 36), 1), round(self.u(12, 24), 1), round(self.u(5, 9), 1))
            at = self._free(self.u(*box[0]), self.u(*box[1]), 0.55 * size[0], box)
            if at is None:
                continue
            hd = 90.0 + self.u(-10, 10) if self.rng.random() < 0.7 else self.u(-10, 10)
            self.buildings.append(("hangar", *at, hd, size[1]))
            out.append(
                self._obj(f"hangar-{i + 1}", "box", *at, size, hd, -25.0 + self.u(-2, 2), 3.0)
            )
        size = (round(self.u(12, 22), 1), round(self.u(8, 12), 1), round(self.u(3.5, 5.5), 1))
        club_box = ((-110.0, 30.0), (40.0, 100.0))
        at = self._free(self.u(*club_box[0]), self.u(*club_box[1]), 0.55 * size[0], club_box)
        if at is not None:
            hd = 90.0 + self.u(-15, 15)
            self.buildings.append(("clubhouse", *at, hd, size[1]))
            out.append(self._obj("clubhouse", "box", *at, size, hd, -29.0, 3.0))
        hut_box = ((-80.0, 140.0), (8.0, 70.0))
        for i in range(int(self.rng.integers(1, 4))):
            size = (round(self.u(3, 6), 1), round(self.u(3, 5), 1), round(self.u(2.5, 3.5), 1))
            at = self._free(self.u(*hut_box[0]), self.u(*hut_box[1]), 3.5, hut_box)
            if at is not None:
                out.append(self._obj(f"hut-{i + 1}", "box", *at, size, self.u(0, 180), -27.0, 1.5))
        if self.rng.random() < 0.7:
            at = self._free(self.u(0, 150), self.u(20, 80), 2.0, ((0.0, 150.0), (20.0, 80.0)))
            if at is not None:
                size = (round(self.u(1.0, 2.0), 2), 0.0, round(self.u(2.5, 4.0), 1))
                out.append(self._obj("fuel-tank", "pole", *at, size, 0.0, -30.0, 0.8))
        for i in range(int(self.rng.integers(1, 4))):
            mast_box = ((-220.0, 220.0), (5.0, 160.0))
            at = self._free(self.u(*mast_box[0]), self.u(*mast_box[1]), 1.0, mast_box)
            if at is not None:
                size = (round(self.u(0.1, 0.2), 2), 0.0, round(self.u(8, 22), 1))
                out.append(self._obj(f"mast-{i + 1}", "pole", *at, size, 0.0, -28.0, 1.0))
        ws_box = ((-40.0, 40.0), (-5.0, 30.0))
        at = self._free(self.u(*ws_box[0]), self.u(*ws_box[1]), 0.5, ws_box)
        if at is not None:
            out.append(self._obj("weather-station", "pole", *at, (0.3, 0.0, 3.0), 0.0, -26.0, 0.5))
        rc, half = self.site.runway_across_m, self.site.runway_half_m
        sock = (self.u(-0.8, 0.8) * half, rc + self.u(22.0, 40.0))
        out.append(self._obj("windsock", "pole", *sock, (0.1, 0.0, 6.0), 0.0, -27.0, 0.7))
        fences = [
            (self.u(-60, 60), rc + self.u(28.0, 40.0), self.u(350, 650), 90.0),
            (self.u(-40, 80), self.u(30.0, 60.0), self.u(150, 300), 90.0 + self.u(-5, 5)),
            (-self.u(150, 300), self.u(-20.0, 100.0), self.u(120, 250), self.u(-5, 5)),
        ]
        for i, (a, c, length, hd) in enumerate(fences):
            size = (round(length, 1), 0.0, round(self.u(1.1, 1.5), 2))
            spacing = round(self.u(3.0, 5.0), 1)
            out.append(self._obj(f"fence-{i + 1}", "line", a, c, size, hd, -27.0, spacing))
        return tuple(out)

    def vegetation(self) -> tuple[Vegetation, ...]:
        rc = self.site.runway_across_m
        out = []
        hedges = [
            ("hedge-north", self.u(-80, 80), self.u(125.0, 175.0), self.u(200, 420), 90.0),
            ("hedge-south", self.u(-80, 80), rc - self.u(28.0, 45.0), self.u(300, 520), 90.0),
            ("hedge-west", -self.u(160, 260), self.u(60, 150), self.u(80, 180), 0.0),
        ]
        for name, a, c, length, hd in hedges:
            if name != "hedge-south" or self.rng.random() < 0.8:
                size = (round(length, 1), round(self.u(1.0, 2.0), 2), round(self.u(1.6, 2.8), 2))
                out.append(self._veg(name, "hedge", a, c, size, hd + self.u(-4, 4)))
        tree_box = ((-260.0, 260.0), (-90.0, 190.0))
        k = 0
        for _ in range(int(self.rng.integers(6, 15))):
            r = round(self.u(2.5, 5.5), 2)
            at = self._free(self.u(*tree_box[0]), self.u(*tree_box[1]), r, tree_box)
            if at is not None:
                k += 1
                size = (r, 0.0, round(r + self.u(2.0, 4.0), 2))
                out.append(self._veg(f"tree-{k}", "tree", *at, size, 0.0))
        return tuple(out)

    def _veg(self, name, kind, a, c, size, heading_rf) -> Vegetation:
        e, n = self.site.to_enu(a, c)
        heading = (heading_rf + self.site.turn_deg()) % 360.0
        return Vegetation(
            name, kind, round(float(e), 3), round(float(n), 3), size, round(heading, 3)
        )

    def parking(self) -> tuple[tuple[float, float, float], ...]:
        """Rows of bays in front of the clubhouse and beside the first hangar."""
        bays = []
        for kind, a, c, _heading, width in self.buildings:
            if kind not in ("clubhouse", "hangar") or (kind == "hangar" and bays):
                continue
            count = (
                int(self.rng.integers(5, 10))
                if kind == "clubhouse"
                else int(self.rng.integers(3, 6))
            )
            front = c - width / 2.0 - self.u(6.0, 10.0)
            start = a - 1.5 * count
            for i in range(count):
                e, n = self.site.to_enu(start + 3.1 * i, front)
                bays.append(
                    (round(float(e), 3), round(float(n), 3), round(self.site.turn_deg() % 360.0, 3))
                )
        return tuple(bays)


# ---------------------------------------------------------------------------------------------
# Scatterers of a site (cached: every recording of a campaign sees the same world)


def _weibull_unit_mean_scale(k: float) -> float:
    return 1.0 / gamma(1.0 + 1.0 / k)


@lru_cache(maxsize=4)
def ground_discretes(
    site_: Site = STRATHAVEN,
    density_m2: float = DISCRETE_CELL_DENSITY_M2,
    shape: float = DISCRETE_WEIBULL_SHAPE,
    tail: float = DISCRETE_TAIL_POWER,
):
    """The fixed discrete ground scatterers of a site, sorted by lookup cell.

    Returns (e, n, u, area_weight_db, cell_of, starts, counts, (i0, j0, ni, nj)):
    area_weight_db is 10 log10(cell area x Weibull power) of each scatterer (the RCS is
    sigma0 = gamma sin(psi) times that); cell_of the lookup cell (i * nj + j) of each,
    starts/counts the slice of each lookup cell in the sorted arrays.
    """
    rng = np.random.default_rng(site_.discrete_seed)
    (e0, e1), (n0, n1) = DISCRETE_EXTENT_M
    c = DISCRETE_CELL_M
    i0, j0 = int(np.floor(e0 / c)), int(np.floor(n0 / c))
    ni, nj = int(np.ceil(e1 / c)) - i0, int(np.ceil(n1 / c)) - j0
    lam = _weibull_unit_mean_scale(shape)
    p_tail = float(np.exp(-((tail / lam) ** shape)))
    counts = rng.poisson(density_m2 * p_tail * c * c, ni * nj)
    cell = np.repeat(np.arange(ni * nj), counts)
    k = cell.size
    e = (cell // nj + i0 + rng.random(k)) * c
    n = (cell % nj + j0 + rng.random(k)) * c
    # the tail of the Weibull: P(w > x | w > tail) = exp(-((x/lam)^k - (tail/lam)^k))
    w = lam * ((tail / lam) ** shape + rng.exponential(1.0, k)) ** (1.0 / shape)
    weight_db = 10.0 * np.log10(w / density_m2)
    u = site_.terrain_u(e, n) + rng.uniform(0.0, 0.3, k)  # grass tussocks to stones and kerbs
    starts = np.cumsum(counts) - counts
    return e, n, u, weight_db, cell, starts, counts, (i0, j0, ni, nj)


@lru_cache(maxsize=4)
def infra_scatterers(site_: Site = STRATHAVEN, objects: tuple[InfraObject, ...] | None = None):
    """Fixed scatterer positions of every infrastructure object (the site's airfield unless
    ``objects`` names others, e.g. with the parked vehicles of one recording).

    Returns (object index, e, n, u, normal_e, normal_n, rcs_db); normals are zero where a
    scatterer is isotropic (poles, posts, roof edges).
    """
    objects = site_.airfield if objects is None else objects
    out = []
    for k, ob in enumerate(objects):
        base = float(site_.terrain_u(ob.e, ob.n))
        if ob.kind == "box":
            out += _box_scatterers(k, ob, base)
        elif ob.kind == "pole":
            r, _, h = ob.size
            z = np.arange(0.3, h + 1e-9, ob.spacing_m)
            m = z.size
            out.append(
                (
                    np.full(m, k),
                    np.full(m, ob.e),
                    np.full(m, ob.n),
                    base + z,
                    np.zeros(m),
                    np.zeros(m),
                    np.full(m, ob.rcs_db),
                )
            )
        elif ob.kind == "line":
            length, _, h = ob.size
            hd = np.radians(ob.heading_deg)
            s = np.arange(-length / 2, length / 2 + 1e-9, ob.spacing_m)
            pe = ob.e + s * np.sin(hd)
            pn = ob.n + s * np.cos(hd)
            for z in (0.6 * h, h):  # posts and top rail
                m = s.size
                out.append(
                    (
                        np.full(m, k),
                        pe,
                        pn,
                        site_.terrain_u(pe, pn) + z,
                        np.zeros(m),
                        np.zeros(m),
                        np.full(m, ob.rcs_db),
                    )
                )
    cat = [np.concatenate([o[i] for o in out]) for i in range(7)]
    # each scatterer's own reflectivity (material, edges, clutter on walls): fixed, not per run
    cat[6] = cat[6] + 2.0 + np.random.default_rng(site_.infra_seed).normal(0.0, 3.0, cat[6].size)
    return (cat[0].astype(np.int32), *[c.astype(np.float64) for c in cat[1:]])


def _box_scatterers(k: int, ob: InfraObject, base: float) -> list[tuple]:
    """A building's four walls (scatterers on a grid, facing out) and its roof edges and
    corners (strong, isotropic)."""
    out = []
    l, w, h = ob.size
    hd = np.radians(ob.heading_deg)
    fwd = np.array([np.sin(hd), np.cos(hd)])
    left = np.array([-np.cos(hd), np.sin(hd)])
    heights = np.arange(0.5, h + 1e-9, ob.spacing_m)
    for sign, axis, half_len, other, half_other in (
        (1, fwd, l / 2, left, w / 2),
        (-1, fwd, l / 2, left, w / 2),
        (1, left, w / 2, fwd, l / 2),
        (-1, left, w / 2, fwd, l / 2),
    ):
        # wall perpendicular to `axis`, at +-half_len along it, spanning `other`
        s = np.arange(-half_other, half_other + 1e-9, ob.spacing_m)
        ss, hh = np.meshgrid(s, heights, indexing="ij")
        c = np.array([ob.e, ob.n]) + sign * half_len * axis
        pe = c[0] + ss.ravel() * other[0]
        pn = c[1] + ss.ravel() * other[1]
        m = pe.size
        out.append(
            (
                np.full(m, k),
                pe,
                pn,
                base + hh.ravel(),
                np.full(m, sign * axis[0]),
                np.full(m, sign * axis[1]),
                np.full(m, ob.rcs_db),
            )
        )
    corners = [(sx * l / 2, sy * w / 2) for sx in (-1, 1) for sy in (-1, 1)]
    ce = np.array([ob.e + a * fwd[0] + b * left[0] for a, b in corners])
    cn = np.array([ob.n + a * fwd[1] + b * left[1] for a, b in corners])
    for z in (h, h * 0.5, 0.3):
        out.append(
            (
                np.full(4, k),
                ce,
                cn,
                np.full(4, base + z),
                np.zeros(4),
                np.zeros(4),
                np.full(4, ob.rcs_db + 6.0),
            )
        )
    return out


@lru_cache(maxsize=4)
def vegetation_scatterers(site_: Site = STRATHAVEN):
    """Fixed scatterers of the site's vegetation, in infra_scatterers' layout (object index,
    e, n, u, normal e, normal n = 0: isotropic, rcs dB): points on each crown's surface and
    on both faces and the top of each hedge, at the object's density, each with its own
    reflectivity (log-normal, 4 dB)."""
    rng = np.random.default_rng(site_.vegetation_seed)
    parts = []
    for k, ob in enumerate(site_.vegetation):
        if ob.kind == "tree":
            r, _, hc = ob.size
            m = max(int(round(4.0 * np.pi * r * r * ob.density_m2)), 1)
            v = rng.standard_normal((m, 3))
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            depth = r * (1.0 - 0.3 * rng.random(m))  # leaves a little inside the envelope
            pe, pn = ob.e + depth * v[:, 0], ob.n + depth * v[:, 1]
            pu = float(site_.terrain_u(ob.e, ob.n)) + hc + depth * v[:, 2]
        else:
            length, width, h = ob.size
            m = max(int(round(length * (2.0 * h + width) * ob.density_m2)), 1)
            hd = np.radians(ob.heading_deg)
            s = (rng.random(m) - 0.5) * length
            face = rng.random(m) * (2.0 * h + width)
            top = face > 2.0 * h
            across = np.where(
                top, (face - 2.0 * h) - width / 2, np.where(face < h, -width / 2, width / 2)
            )
            z = np.where(top, h, np.mod(face, h))
            pe = ob.e + s * np.sin(hd) - across * np.cos(hd)
            pn = ob.n + s * np.cos(hd) + across * np.sin(hd)
            pu = site_.terrain_u(pe, pn) + z
        parts.append((np.full(m, k), pe, pn, pu, np.full(m, ob.rcs_db)))
    oi, pe, pn, pu, rcs = (np.concatenate([p[i] for p in parts]) for i in range(5))
    rcs = rcs + 4.0 * rng.standard_normal(rcs.size)
    z = np.zeros(oi.size)
    return oi.astype(np.int32), pe, pn, pu, z, z.copy(), rcs


def parked_vehicles(site_: Site, rng: np.random.Generator) -> tuple[InfraObject, ...]:
    """The vehicles of one recording: each bay taken with PARKING_OCCUPANCY, a car or a van."""
    bays = site_.parking_bays
    taken = rng.random(len(bays)) < PARKING_OCCUPANCY
    van = rng.random(len(bays)) < 0.25
    turn = rng.normal(0.0, 4.0, len(bays))
    out = []
    for i, (e, n, hd) in enumerate(bays):
        if taken[i]:
            size = (5.2, 2.0, 2.3) if van[i] else (4.5, 1.8, 1.5)
            out.append(InfraObject(f"vehicle-{i + 1}", "box", e, n, size, hd + turn[i], -34.0, 1.5))
    return tuple(out)
