"""The campaign doctor's ``--estimate-offsets``: the target clock offsets the sync stage would
estimate, from in-memory ingest tables (nothing written). Apart from pipeline.core.inputs.doctor so
that ingest, which runs the doctor's other checks, does not depend on the sync code.
"""

from __future__ import annotations

from pipeline.core.inputs import ingest
from pipeline.core.inputs.doctor import Examination
from pipeline.core.labelling.sync import Track, synchronise


def estimate_offsets(ex: Examination, params) -> None:
    """The target clock offsets sync would estimate, from in-memory ingest tables."""
    c = ex.campaign
    if not ex.recordings or c.host not in ex.logs or not ex.logs[c.host]:
        ex.add("warning", "--estimate-offsets", "needs readable recordings and host logs")
        return
    origin = c.ground_station.origin
    tracks = {}
    for drone, logs in ex.logs.items():
        df, _ = ingest.poses_table(drone, [(lg.path.name, lg.table) for lg in logs], origin)
        tracks[drone] = Track.from_poses(df)
    tables = {name: ingest.points_table(name, rec)[0] for name, rec in ex.recordings.items()}
    p = params.sync.model_copy(update={"estimate_offset": True})
    rep = synchronise(c, tracks, tables, p, params.gate, lambda *_: None)
    ex.offsets = rep["offsets"]
    for d, info in ex.offsets.items():
        est = info.get("estimate", {})
        if est.get("offset_s") is None:
            ex.add("warning", f"offset {d}", f"not observable: {est.get('reason')}")
        else:
            ex.add("ok", f"offset {d}", f"estimated {est['offset_s']:+.3f} s")
