"""Checks that need more than params.yaml: the names params.yaml gives must exist.

`check_params` (the first stage) runs these after params.yaml itself has parsed.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.core.base.params import ParamsError
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.inputs.recordings import check_recordings


def check_against_campaign(
    campaign_dir: str | Path,
    bev_recording: str | None = None,
    listed: list[str] | None = None,
) -> dict:
    """Validate the campaign's campaign.yaml and the params that name things in it
    (`data.campaign`, `evaluate.bev_recording`, `data.recordings` unless ``listed`` is None).

    Returns a short summary (the campaign's name and recordings); raises ``CampaignError``
    for a bad campaign.yaml and ``ParamsError`` for a name that does not exist.
    """
    campaign_dir = Path(campaign_dir)
    if not campaign_dir.is_dir():
        raise ParamsError(
            f"params.yaml: `data.campaign`: {str(campaign_dir)!r} is not a folder "
            "(a campaign folder holds campaign.yaml, radar/, flightlogs/; DATA_FORMATS.md)"
        )
    campaign = load_campaign(campaign_dir)
    recordings = sorted(p.stem for p in (campaign_dir / "radar").glob("*.mcap"))
    if listed is not None:
        check_recordings(listed, campaign_dir)
    bev = bev_recording
    if bev is not None and bev not in recordings:
        raise ParamsError(
            f"params.yaml: `evaluate.bev_recording`: {bev!r} is not a recording of "
            f"{campaign_dir} (its radar/*.mcap: {recordings}); use one of them or null"
        )
    return {"campaign": campaign.name, "recordings": len(recordings)}
