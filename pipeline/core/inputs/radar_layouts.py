"""Named PointCloud2 layouts of real radar ROS drivers (``radar.preset`` in campaign.yaml).

A preset says which of a driver's PointField names carries each contract field (x, y, z,
doppler, power), what its power field measures (``power_kind``) and the sign convention of
its radial velocity. The layouts are those of ``../shared/realdata/radar_layouts.json``, read
from each driver's source (see that folder's README for the repositories and commits).

``resolve_mapping`` turns ``campaign.yaml``'s ``radar`` section into the mapping used for one
recording's layout; ``suggest`` finds the preset (or an explicit ``fields`` mapping) that
fits a layout, for the missing-field error and the campaign doctor.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from pipeline.core.base.schema import RADAR_FIELD_ALIASES, RADAR_FIELDS

POWER_KINDS: dict[str, str] = {
    "power_db": "received power in dB",
    "rcs_dbsm": "radar cross-section in dBsm",
    "snr_db": "signal-to-noise ratio in dB",
}


@dataclass(frozen=True)
class Preset:
    radar: str
    fields: dict[str, str]  # contract field -> the driver's PointField name
    power_kind: str
    doppler_sign: int = 1
    source: str = ""


PRESETS: dict[str, Preset] = {
    "oculii_eagle": Preset(
        "Oculii EAGLE (the paper's radar)",
        {"x": "x", "y": "y", "z": "z", "doppler": "doppler", "power": "power"},
        "power_db",
        source="iphone7743/oculii_radar_driver2 @ 11ec24bc",
    ),
    "continental_ars548": Preset(
        "Continental ARS548 (packed 29-byte points, RCS as INT8 dBsm)",
        {"x": "x", "y": "y", "z": "z", "doppler": "v", "power": "RCS"},
        "rcs_dbsm",
        source="robotics-upo/ars548_ros @ 1e70b83f",
    ),
    "smartmicro_umrr": Preset(
        "smartmicro UMRR / DRVEGRD",
        {"x": "x", "y": "y", "z": "z", "doppler": "radial_speed", "power": "power"},
        "power_db",
        source="smartmicro/smartmicro_ros2_radars @ ad4e9b21",
    ),
    "provizio": Preset(
        "Provizio 5D radar (radar-relative radial velocity, SNR)",
        {
            "x": "x",
            "y": "y",
            "z": "z",
            "doppler": "radar_relative_radial_velocity",
            "power": "signal_to_noise_ratio",
        },
        "snr_db",
        source="provizio/provizio_radar_api_ros2 @ a33d0f42",
    ),
    "ti_mmwave_radarpoint": Preset(
        "TI mmWave, ibcn-cloudlet fork's RadarPoint (intensity = SNR in dB, doppler)",
        {"x": "x", "y": "y", "z": "z", "doppler": "doppler", "power": "intensity"},
        "snr_db",
        source="ibcn-cloudlet/ti_mmwave_rospkg @ a4e5c221",
    ),
}

# Field names that may carry a radial velocity / a return strength, for suggestions only.
_VELOCITY_HINTS = ("doppler", "velocity", "speed", "vel", "v", "vr", "radial")
_POWER_HINTS = ("power", "rcs", "snr", "intensity", "signal_to_noise_ratio", "amplitude")

WHY_DOPPLER = (
    "the model's input features are x, y, z, power and doppler (Arroyo et al.), and the "
    "radial velocity is what tells a flying drone or airplane from ground clutter at the same "
    "place; without it this recording cannot be segmented"
)


@dataclass(frozen=True)
class Mapping:
    """What one recording's fields were read as: contract field -> PointField name."""

    fields: dict[str, str]
    preset: str | None
    power_kind: str
    doppler_sign: int
    stamp: str

    def as_dict(self) -> dict:
        return {
            "fields": dict(self.fields),
            "preset": self.preset,
            "power_kind": self.power_kind,
            "doppler_sign": self.doppler_sign,
            "stamp": self.stamp,
        }


def effective_power_kind(preset: str | None, fields: dict | None, power_kind: str | None) -> str:
    """``power_kind`` as set; else the preset's (unless ``fields`` remaps power); else power_db."""
    if power_kind is not None:
        return power_kind
    if preset is not None and not (fields and "power" in fields):
        return PRESETS[preset].power_kind
    return "power_db"


def wanted_names(preset: str | None, fields: dict | None) -> dict[str, tuple[str, ...]]:
    """Contract field -> the PointField names accepted for it, first match wins."""
    want: dict[str, tuple[str, ...]] = {k: tuple(v) for k, v in RADAR_FIELD_ALIASES.items()}
    if preset is not None:
        want.update({k: (v,) for k, v in PRESETS[preset].fields.items()})
    if fields:
        want.update({k: (v,) for k, v in fields.items()})
    return want


def fitting_presets(names: set[str]) -> list[str]:
    """Presets whose every field is among ``names`` (most specific first)."""
    fit = [p for p, spec in PRESETS.items() if set(spec.fields.values()) <= names]
    return sorted(fit, key=lambda p: -len(set(PRESETS[p].fields.values()) - {"x", "y", "z"}))


def velocity_candidates(names: list[str]) -> list[str]:
    """Field names that may hold a radial velocity (ground-relative ones excluded)."""
    out = []
    for n in names:
        low = n.lower()
        if "ground" in low:  # Provizio's ground-relative velocity is not the radial one
            continue
        tokens = set(re.split(r"[^a-z0-9]+", low))
        if tokens & set(_VELOCITY_HINTS) or any(
            h in low for h in ("doppler", "velocity", "speed", "radial")
        ):
            out.append(n)
    return out


def power_candidates(names: list[str]) -> list[str]:
    return [n for n in names if any(h in n.lower() for h in _POWER_HINTS)]


def suggest(names: list[str]) -> str:
    """A sentence saying which preset or ``fields`` mapping fits a layout with these names."""
    fit = fitting_presets(set(names))
    if fit:
        p = fit[0]
        return (
            f"these fields fit preset {p!r} ({PRESETS[p].radar}): set `radar.preset: {p}` "
            "in campaign.yaml"
        )
    vel, pwr = velocity_candidates(names), power_candidates(names)
    if vel or pwr:
        d = vel[0] if vel else "<radial velocity field>"
        p = pwr[0] if pwr else "<power field>"
        return (
            f"map the fields in campaign.yaml: `radar.fields: {{doppler: {d}, power: {p}}}` "
            "(and `radar.power_kind` to what the power field measures: "
            + " | ".join(POWER_KINDS)
            + ")"
        )
    return (
        f"name them in campaign.yaml `radar.fields` (contract fields {list(RADAR_FIELDS)}) "
        f"or use a preset ({', '.join(PRESETS)})"
    )


# What a model was trained on travels with it (window meta -> model meta.json); predict warns
# when it meets another kind.
def power_kind_of(ingest_report: str | Path) -> str:
    """What the power feature measures in an ingested campaign (power_db when not recorded)."""
    data = json.loads(Path(ingest_report).read_text())
    return data.get("power_kind") or "power_db"


def power_kind_mismatch(model_kind: str | None, data_kind: str | None) -> str | None:
    """A warning when a model trained on one power kind is asked to predict on another."""
    model_kind, data_kind = model_kind or "power_db", data_kind or "power_db"
    if model_kind == data_kind:
        return None
    return (
        f"the model was trained on power_kind {model_kind!r} ({POWER_KINDS[model_kind]}) but "
        f"this campaign's power field is {data_kind!r} ({POWER_KINDS[data_kind]}): the power "
        "feature means something else, expect worse predictions"
    )
