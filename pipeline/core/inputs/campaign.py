"""Load and validate ``campaign.yaml`` (DATA_FORMATS.md, "campaign.yaml")."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from pipeline.core.base.names import inside, name_problem
from pipeline.core.base.schema import CLASS_NAMES, RADAR_FIELDS
from pipeline.core.base.yaml_safe import YamlError, load_yaml
from pipeline.core.inputs.radar_layouts import PRESETS, effective_power_kind


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class GroundStation(_Strict):
    lat_deg: float = Field(ge=-90, le=90)
    lon_deg: float = Field(ge=-180, le=180)
    alt_m: float

    @property
    def origin(self) -> tuple[float, float, float]:
        return (self.lat_deg, self.lon_deg, self.alt_m)


class Mount(_Strict):
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0

    @property
    def ypr(self) -> tuple[float, float, float]:
        return (self.yaw_deg, self.pitch_deg, self.roll_deg)


class Radar(_Strict):
    topic: str
    mount: Mount = Mount()
    clock_offset_s: float = 0.0
    # The recording's field names (DATA_FORMATS.md, "Radar field mapping"): a named driver
    # layout, explicit names overriding it, what the power field measures, the Doppler sign
    # convention and where each frame's time comes from.
    preset: str | None = None
    fields: dict[str, str] | None = None
    power_kind: Literal["power_db", "rcs_dbsm", "snr_db"] | None = None
    doppler_sign: Literal[1, -1] = 1
    stamp: Literal["header", "log_time"] = "header"

    @model_validator(mode="after")
    def _mapping(self) -> Radar:
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(
                f"preset {self.preset!r} is not a known driver layout; expected one of "
                f"{list(PRESETS)} (or name the fields with `fields`)"
            )
        unknown = sorted(set(self.fields or {}) - set(RADAR_FIELDS))
        if unknown:
            raise ValueError(
                f"fields: {unknown} are not contract fields; the keys are the contract's names "
                f"{list(RADAR_FIELDS)}, the values the recording's PointField names"
            )
        return self

    @property
    def effective_power_kind(self) -> str:
        return effective_power_kind(self.preset, self.fields, self.power_kind)


class Dims(_Strict):
    l: float = Field(gt=0)  # noqa: E741 - the contract's name
    w: float = Field(gt=0)
    h: float = Field(gt=0)


class Drone(_Strict):
    role: Literal["host", "target"]
    format: Literal["airdata", "dji-log-parser"]
    clock_offset_s: float = 0.0
    # Only for targets: the class they are auto-labelled with and their size.
    class_: str | None = Field(default=None, alias="class")
    dims_m: Dims | None = None

    @model_validator(mode="after")
    def _target_fields(self) -> Drone:
        if self.role == "target":
            if self.class_ is None or self.dims_m is None:
                raise ValueError("a role: target drone needs `class` and `dims_m`")
        if self.class_ is not None and self.class_ not in CLASS_NAMES:
            raise ValueError(f"class {self.class_!r} is not one of {list(CLASS_NAMES)}")
        return self


class Campaign(_Strict):
    name: str
    ground_station: GroundStation
    altitude_datum: str = "msl"
    radar: Radar
    drones: dict[str, Drone]

    @model_validator(mode="after")
    def _one_host(self) -> Campaign:
        for k in self.drones:  # flightlogs/<drone>/, processed/ingest/poses/<drone>.parquet
            problem = name_problem(k)
            if problem:
                raise ValueError(f"`drones`: drone name {k!r} {problem}")
        hosts = [k for k, d in self.drones.items() if d.role == "host"]
        if len(hosts) != 1:
            raise ValueError(f"exactly one drone must have role: host, found {hosts}")
        return self

    @property
    def host(self) -> str:
        return next(k for k, d in self.drones.items() if d.role == "host")

    @property
    def targets(self) -> dict[str, Drone]:
        return {k: d for k, d in self.drones.items() if d.role == "target"}


class CampaignError(ValueError):
    """A campaign folder or campaign.yaml that does not follow the contract."""


def load_campaign(campaign_dir: str | Path) -> Campaign:
    """Read ``<campaign_dir>/campaign.yaml``; errors name the file and the bad key."""
    path = Path(campaign_dir) / "campaign.yaml"
    if not path.is_file():
        raise CampaignError(
            f"{path}: missing; every campaign needs a campaign.yaml (see DATA_FORMATS.md)"
        )
    try:
        raw = load_yaml(path)
    except YamlError as exc:
        raise CampaignError(str(exc)) from None
    if not isinstance(raw, dict):
        raise CampaignError(
            f"{path}: expected a mapping at the top level, got {type(raw).__name__}"
        )
    try:
        campaign = Campaign.model_validate(raw)
    except ValidationError as exc:
        raise CampaignError(f"{path}: {_format_errors(exc)}") from None
    check_links(campaign_dir)
    return campaign


def check_links(campaign_dir: str | Path) -> None:
    """Refuse a symbolic link in the campaign that leads outside it (a DVC cache with
    `cache.type: symlink` excepted): a reader follows links only inside its campaign."""
    root = Path(campaign_dir)
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(folder, name)
            if not p.is_symlink():
                continue
            target = p.resolve()
            parts = target.parts
            in_cache = any(parts[i : i + 2] == (".dvc", "cache") for i in range(len(parts)))
            if not (inside(target, root) or in_cache):
                raise CampaignError(
                    f"{p}: a symbolic link to {target}, outside the campaign {root}: "
                    "copy the file into the campaign (links are followed only inside it)"
                )


def _format_errors(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "<top>"
        parts.append(f"key `{key}`: {err['msg']}")
    return "; ".join(parts)
