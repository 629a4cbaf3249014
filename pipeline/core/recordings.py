"""The campaign's recordings, as params.yaml lists them (`data.recordings`) for dvc.yaml.

dvc.yaml's per-recording stages (`ingest@<rec>`, `sync@<rec>`, ...; DESIGN.md) iterate over
`data.recordings` with `foreach`: DVC needs the list when it parses dvc.yaml, before the
campaign exists on a fresh clone (raw/dvc.yaml's `simulate` writes it). check_inputs compares
the list with the campaign's radar/ folder (`check_recordings`); `python -m pipeline.recordings
--write` rewrites the list from the campaign, leaving every other byte of params.yaml alone
(`set_recordings_text`).
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from pipeline.core.params import ParamsError

FIX_COMMAND = "python -m pipeline.recordings --write"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def campaign_recordings(campaign_dir: str | Path) -> list[str]:
    """The recordings of a campaign: the stems of radar/*.mcap, sorted."""
    return sorted(p.stem for p in Path(campaign_dir, "radar").glob("*.mcap"))


def check_names(names: list[str], where: str) -> None:
    """A recording name becomes a DVC stage name and a file name: plain characters only."""
    bad = [n for n in names if not _NAME.match(n)]
    if bad:
        raise ParamsError(
            f"{where}: recording name(s) {bad} are not plain names (letters, digits, '.', '_', "
            "'-'; not starting with '.', '_' or '-'): rename the MCAP file(s)"
        )
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ParamsError(f"{where}: recording(s) {dup} listed more than once")


def check_recordings(listed: list[str], campaign_dir: str | Path) -> list[str]:
    """Refuse a `data.recordings` that is not exactly the campaign's radar/*.mcap stems."""
    found = campaign_recordings(campaign_dir)
    check_names(found, f"{Path(campaign_dir) / 'radar'}")
    check_names(list(listed), "params.yaml: `data.recordings`")
    missing = sorted(set(found) - set(listed))
    extra = sorted(set(listed) - set(found))
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"not listed (new in {Path(campaign_dir) / 'radar'}): {missing}")
        if extra:
            parts.append(f"listed but without radar/<name>.mcap: {extra}")
        raise ParamsError(
            f"params.yaml: `data.recordings` disagrees with the campaign {campaign_dir}: "
            + "; ".join(parts)
            + f". Run `{FIX_COMMAND}` to set the list from the campaign"
        )
    if list(listed) != found:
        raise ParamsError(
            f"params.yaml: `data.recordings` must be sorted by name ({found}); run `{FIX_COMMAND}`"
        )
    return found


def _block_end(lines: list[str], start: int, indent: int) -> int:
    """First line after `start` that is indented <= indent (blank and comment lines skipped)."""
    j = start + 1
    while j < len(lines):
        s = lines[j]
        if s.strip() and not s.lstrip().startswith("#"):
            ind = len(s) - len(s.lstrip(" "))
            if ind < indent or (ind == indent and not s.lstrip().startswith("- ")):
                break
        j += 1
    while j > start + 1 and not lines[j - 1].strip():
        j -= 1  # trailing blank lines belong to what follows
    return j


def set_recordings_text(text: str, names: list[str]) -> str:
    """params.yaml text with `data.recordings` set to names; every other line unchanged."""
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines[-1] += "\n"
    block = [f"{n}\n" for n in names]
    data = next((i for i, s in enumerate(lines) if re.match(r"^data:\s*(#.*)?$", s)), None)
    if data is None:
        new = ["data:\n", "  recordings:\n" if names else "  recordings: []\n"]
        out = lines + new + [f"  - {n}" for n in block]
    else:
        end = _block_end(lines, data, 1)
        body = [s for s in lines[data + 1 : end] if s.strip() and not s.lstrip().startswith("#")]
        ind = min((len(s) - len(s.lstrip(" ")) for s in body), default=2) or 2
        pad = " " * ind
        rec = next(
            (i for i in range(data + 1, end) if re.match(rf"^{pad}recordings:", lines[i])),
            None,
        )
        head = f"{pad}recordings:\n" if names else f"{pad}recordings: []\n"
        new = [head] + [f"{pad}- {n}" for n in block]
        if rec is None:
            out = lines[:end] + new + lines[end:]
        else:
            stop = _block_end(lines, rec, ind)
            out = lines[:rec] + new + lines[stop:]
    result = "".join(out)
    got = yaml.safe_load(result)
    want = yaml.safe_load(text) or {}
    want.setdefault("data", {})
    if want["data"] is None:
        want["data"] = {}
    want["data"]["recordings"] = list(names)
    if got != want:
        raise ParamsError(
            "params.yaml: could not rewrite `data.recordings` in place; edit it by hand"
        )
    return result
