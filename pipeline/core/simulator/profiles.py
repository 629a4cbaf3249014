"""Campaign profiles: which recordings a simulated campaign holds, and the scenes they show.

`paper`: the paper's campaign (about 2 h of flight in a dozen recordings: M300 waypoint
missions, Mini flights, low passes at the buildings, airplanes on the circuit, mixed scenes).
`tiny`: under a minute of flight with every class, for tests and CI.
`x10`: ten sorties of the paper's campaign (about 20 h, about 11 M returns; the same scene
mix, new tracks and clutter per recording), for the scale benchmark (bench/bench_scale.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.core.simulator import scenario as sc
from pipeline.core.simulator.site import Site


@dataclass(frozen=True)
class RecordingPlan:
    name: str
    kind: str  # m300 | mini | low | circuit | mixed
    duration_s: float
    variant: dict = field(default_factory=dict)


PAPER: tuple[RecordingPlan, ...] = (
    RecordingPlan(
        "rec01_m300_zigzag", "m300", 1100, dict(pattern="zigzag", host=(-330, 40, 48, 290))
    ),
    RecordingPlan(
        "rec02_m300_radial", "m300", 1000, dict(pattern="radial", host=(-300, 120, 52, 330))
    ),
    RecordingPlan(
        "rec03_m300_vertical", "m300", 1000, dict(pattern="vertical", host=(-350, 0, 55, 270))
    ),
    RecordingPlan("rec04_mini_manual", "mini", 200, dict(host=(-300, 100, 12, 300))),
    RecordingPlan("rec05_buildings_low", "low", 170, dict(route="a")),
    RecordingPlan("rec06_circuit_27", "circuit", 210, dict(host=(220, -60, 15, 250), direction=1)),
    RecordingPlan(
        "rec07_m300_zigzag", "m300", 1100, dict(pattern="zigzag", host=(-280, 160, 42, 0))
    ),
    RecordingPlan("rec08_mixed", "mixed", 250, dict(host=(-20, 10, 12, 45))),
    RecordingPlan("rec09_mini_buildings", "mini", 180, dict(host=(-40, 20, 9, 60))),
    RecordingPlan("rec10_furniture_low", "low", 170, dict(route="b")),
    RecordingPlan(
        "rec11_m300_radial", "m300", 1100, dict(pattern="radial", host=(-360, 80, 45, 250))
    ),
    RecordingPlan(
        "rec12_circuit_09", "circuit", 210, dict(host=(-150, -70, 20, 110), direction=-1)
    ),
)

TINY: tuple[RecordingPlan, ...] = (
    RecordingPlan("tiny01_mixed", "mixed", 30, dict(host=(-20, 10, 10, 45), m300_r_max=45.0)),
    RecordingPlan(
        "tiny02_circuit",
        "circuit",
        24,
        dict(host=(220, -60, 15, 250), direction=1, first_pass_s=-22.0),
    ),
)

# Sortie k repeats the paper's plans under new names; every recording draws its own random
# stream (seeded by simulate.seed and its index), so tracks and clutter differ per sortie.
X10: tuple[RecordingPlan, ...] = tuple(
    RecordingPlan(f"s{k:02d}_{plan.name}", plan.kind, plan.duration_s, plan.variant)
    for k in range(1, 11)
    for plan in PAPER
)

PROFILES: dict[str, tuple[RecordingPlan, ...]] = {"paper": PAPER, "tiny": TINY, "x10": X10}

PRE_S = 30.0  # log time before the recording starts (take-off, climb)
POST_S = 10.0


def _host_pose(variant, place):
    e, n, agl, yaw = variant["host"]
    e, n, yaw = place(float(e), float(n), float(yaw))
    return e, n, float(agl), yaw


def build_scene(
    plan: RecordingPlan, duration: float, rng: np.random.Generator, site: Site
) -> sc.Scene:
    """The scene of one recording at a site: its host's spots and routes (written in the
    site's runway frame, placed by Site.spot_frame) and its targets' tracks."""
    builders = {
        "m300": _m300_scene,
        "mini": _mini_scene,
        "low": _low_scene,
        "circuit": _circuit_scene,
        "mixed": _mixed_scene,
    }
    if plan.kind not in builders:
        raise ValueError(f"unknown scene kind {plan.kind!r} in recording {plan.name}")
    return builders[plan.kind](plan, duration, rng, site, site.spot_frame(plan.name))


def _m300_target(wps, duration, rng) -> sc.Target:
    """The M300 flying its mission from before the recording to after it, logged."""
    m300 = sc.track_from_waypoints(-PRE_S - 5.0, duration + POST_S + 1.0, wps, rng, smooth_s=1.0)
    return sc.Target("m300", "m300", m300, [(-PRE_S, duration + POST_S)], logged=True)


def _mini_target(wps, duration, rng) -> sc.Target:
    """The Mini flying over the recording, not logged."""
    mini = sc.track_from_waypoints(
        -PRE_S - 5.0, duration + POST_S + 1.0, wps, rng, smooth_s=0.6, wander_m=0.05
    )
    return sc.Target("mini", "mini", mini, [(0.0, duration)])


def _m300_scene(plan, duration, rng, site, place) -> sc.Scene:
    v = plan.variant
    e, n, agl, yaw = _host_pose(v, place)
    spots = [(0.0, e, n, agl, yaw)]
    # the host holds its spot, now and then re-positions (incursions/exits of the volume)
    t = 0.0
    while t < duration:
        t_next = t + float(rng.uniform(150.0, 260.0))
        if t_next >= duration:
            break
        spots.append((t_next, *spots[-1][1:]))
        de, dn = rng.uniform(-15, 15, 2)
        spots.append(
            (
                t_next + 12.0,
                e + de,
                n + dn,
                agl + float(rng.uniform(-5, 5)),
                yaw + float(rng.uniform(-20, 20)),
            )
        )
        t = t_next + 12.0
    host = sc.host_hover_track(site, rng, duration, spots, PRE_S, POST_S, place(-300.0, 30.0)[:2])
    hu = float(site.terrain_u(e, n)) + agl
    wps = sc.m300_mission(
        site,
        rng,
        (e, n, hu, yaw),
        0.0,
        duration,
        v["pattern"],
        PRE_S,
        r_max=float(v.get("m300_r_max", 150.0)),
        min_agl=8.0,
    )
    m300 = _m300_target(wps, duration, rng)
    return sc.Scene(plan.name, plan.kind, duration, host, [m300], PRE_S, POST_S)


def _mini_scene(plan, duration, rng, site, place) -> sc.Scene:
    e, n, agl, yaw = _host_pose(plan.variant, place)
    spots = [(0.0, e, n, agl, yaw)]
    t = 0.0
    while True:  # the pilot turns the host to keep the Mini in view now and then
        t += float(rng.uniform(40.0, 90.0))
        if t >= duration:
            break
        spots.append((t, *spots[-1][1:]))
        # the host drifts to a new spot to follow the Mini: static returns get
        # ego-motion Doppler
        de, dn = rng.uniform(-10, 10, 2)
        move = float(rng.uniform(5.0, 12.0))
        spots.append(
            (
                t + move,
                e + de,
                n + dn,
                agl + float(rng.uniform(-3, 3)),
                yaw + float(rng.uniform(-25, 25)),
            )
        )
        t += move
    host = sc.host_hover_track(site, rng, duration, spots, PRE_S, POST_S, place(-300.0, 30.0)[:2])
    hu = float(site.terrain_u(e, n)) + agl
    wps = sc.mini_flight(site, rng, (e, n, hu, yaw), 0.0, duration + POST_S)
    mini = _mini_target(wps, duration, rng)
    return sc.Scene(plan.name, plan.kind, duration, host, [mini], PRE_S, POST_S)


def _low_scene(plan, duration, rng, site, place) -> sc.Scene:
    host = sc.host_hover_track(
        site,
        rng,
        duration,
        _low_route(rng, duration, plan.variant["route"], place),
        PRE_S,
        POST_S,
        pad=place(-60.0, 0.0)[:2],
        smooth_s=1.5,
    )
    return sc.Scene(plan.name, plan.kind, duration, host, [], PRE_S, POST_S)


def _circuit_scene(plan, duration, rng, site, place) -> sc.Scene:
    v = plan.variant
    e0, n0 = (float(x) for x in v["host"][:2])
    e, n, agl, yaw = _host_pose(v, place)
    spots = [(0.0, e, n, agl, yaw)]
    host = sc.host_hover_track(
        site, rng, duration, spots, PRE_S, POST_S, pad=place(e0 + 10.0, n0 + 40.0)[:2]
    )
    targets = []
    t = float(v.get("first_pass_s", rng.uniform(-10.0, 40.0)))
    while t < duration:
        wps, t_end = sc.airplane_pass(site, rng, t, int(v["direction"]))
        tr = sc.track_from_waypoints(
            wps[0][0], wps[-1][0], wps, rng, smooth_s=1.5, wander_m=0.0, aircraft=True
        )
        targets.append(sc.Target("airplane", "airplane", tr, [(wps[0][0], wps[-1][0])]))
        t = t_end + float(rng.uniform(60.0, 100.0))  # downwind and base legs, out of view
    return sc.Scene(plan.name, plan.kind, duration, host, targets, PRE_S, POST_S)


def _mixed_scene(plan, duration, rng, site, place) -> sc.Scene:
    v = plan.variant
    e0, n0 = (float(x) for x in v["host"][:2])
    e, n, agl, yaw = _host_pose(v, place)
    # the second spot is 5 m ahead-right of the first in the runway frame
    e2, n2, yaw2 = place(e0 + 5.0, n0 + 3.0, float(v["host"][3]) - 10.0)
    spots = [
        (0.0, e, n, agl, yaw),
        (duration * 0.5, e, n, agl, yaw),
        (duration * 0.5 + 6.0, e2, n2, agl + 1.5, yaw2),
    ]
    host = sc.host_hover_track(
        site, rng, duration, spots, PRE_S, POST_S, pad=place(e0 - 20.0, n0 - 10.0)[:2]
    )
    hu = float(site.terrain_u(e, n)) + agl
    r_max = float(v.get("m300_r_max", 60.0))
    wps = sc.m300_mission(
        site,
        rng,
        (e, n, hu, yaw),
        -8.0,
        duration,
        "radial",
        PRE_S,
        r_max=r_max,
        min_agl=9.0,
        lead_s=2.0,
        hold_s=None,
    )
    m300 = _m300_target(wps, duration, rng)
    wps = sc.mini_flight(site, rng, (e, n, hu, yaw + 25.0), -5.0, duration + POST_S, r_hi=36.0)
    mini = _mini_target(wps, duration, rng)
    return sc.Scene(plan.name, plan.kind, duration, host, [m300, mini], PRE_S, POST_S)


def _low_route(rng, duration, route, place):
    """Low flying at the buildings / airfield furniture: slow legs, hovers, looking north/east
    (at Strathaven; the runway frame's left and along elsewhere)."""
    if route == "a":
        legs = [
            (-60, 5, 8, 30),
            (-20, 30, 3, 40),
            (10, 45, 14, 50),
            (30, 55, 5, 20),
            (0, 60, 18, 0),
            (-30, 50, 6, 350),
            (-10, 20, 3, 60),
            (40, 25, 10, 80),
            (80, 20, 16, 40),
            (20, 10, 4, 30),
        ]
    else:
        legs = [
            (120, 0, 12, 20),
            (140, 10, 4, 350),
            (100, 30, 3, 60),
            (60, 40, 16, 20),
            (-80, 35, 6, 70),
            (-150, 40, 10, 40),
            (-200, 60, 3, 60),
            (-100, 20, 18, 30),
            (0, 10, 5, 10),
            (50, 15, 9, 45),
        ]
    spots = []
    t = 0.0
    i = 0
    while t < duration:
        e, n, agl, yaw = legs[i % len(legs)]
        e += float(rng.uniform(-5, 5))
        n += float(rng.uniform(-5, 5))
        agl = max(2.5, agl + float(rng.uniform(-1.0, 1.0)))
        e, n, yaw = place(float(e), float(n), float(yaw))
        if spots:
            pe, pn = spots[-1][1], spots[-1][2]
            t += float(np.hypot(e - pe, n - pn)) / float(rng.uniform(1.0, 3.0))
        spots.append((t, e, n, agl, yaw))
        hold = float(rng.uniform(5.0, 25.0))
        spots.append((t + hold, e, n, agl, yaw + float(rng.uniform(-15, 15))))
        t += hold
        i += 1
    return spots
