"""The campaign's recordings, as params.yaml lists them (`data.recordings`), and the
per-recording dvc.yaml files written from that list.

Each recording's stages (ingest, sync, label_gps, label_region, merge_labels; DESIGN.md) live
in recordings/<recording>/dvc.yaml, written from recordings/stages.template.yaml
(`write_recording_stages`): DVC needs them when it builds the DAG, before the campaign exists
on a fresh clone (raw/dvc.yaml's `simulate` writes it), so the list is params.yaml's.
check_inputs compares the list with the campaign's radar/ folder (`check_recordings`) and the
files with the list and the template (`check_recording_stages`); `python -m
pipeline.tools.recordings --write` rewrites the list from the campaign, leaving every other byte of
params.yaml alone (`set_recordings_text`), then the files.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from pipeline.core.base import paths
from pipeline.core.base.files import write_text
from pipeline.core.base.params import ParamsError

FIX_COMMAND = "python -m pipeline.tools.recordings --write"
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
            + f". Run `{FIX_COMMAND} --campaign {campaign_dir}` to set the list from the "
            "campaign (and data.campaign; then `dvc repro` or `dvc exp run` as before)"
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


def is_simulated(campaign_dir: str | Path, simulate_out: str | Path) -> bool:
    """A campaign the simulator wrote: `simulate.out` itself, or a folder holding the
    simulator's simulation.json (a copy of a simulated campaign)."""
    c = Path(campaign_dir)
    return c == Path(simulate_out) or (c / "simulation.json").is_file()


def check_generalise_fits(campaign_dir: str | Path, g, simulate_out: str) -> None:
    """Refuse the simulated unseen-flight and unseen-site protocols for a campaign the
    simulator did not write: they would score the user's model on another radar's simulated
    flights."""
    for key in ("seeds", "sites"):
        values = list(getattr(g, key))
        if values and not is_simulated(campaign_dir, simulate_out):
            raise ParamsError(
                f"params.yaml: `generalise.{key}` {values} simulate unseen campaigns of the "
                f"simulator's radar; they say nothing about {campaign_dir}. Set "
                f"`generalise.{key}: []` (`python -m pipeline.tools.recordings --write "
                f"--campaign {campaign_dir}` does), and name your own unseen campaigns in "
                "`generalise.campaigns` (e.g. [raw/other-day]) to score the model on them"
            )
    if str(campaign_dir).rstrip("/") in g.campaigns:
        raise ParamsError(
            f"params.yaml: `generalise.campaigns` holds data.campaign ({campaign_dir}): the "
            "training campaign is not unseen"
        )
    for c in g.campaigns:
        if not Path(c, "campaign.yaml").is_file():
            raise ParamsError(
                f"params.yaml: `generalise.campaigns`: {c}/campaign.yaml not found (an unseen "
                "campaign is a folder like data.campaign; `dvc add` it)"
            )


def set_param_text(text: str, section: str, key: str, value) -> str:
    """params.yaml text with top-level ``section``'s ``key`` set to ``value`` (written as a
    one-line YAML flow value); every other line unchanged, checked by parsing both."""
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines[-1] += "\n"
    flow = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    if flow.endswith("\n...") or flow.endswith("..."):
        flow = flow.removesuffix("...").strip()
    head = next(
        (i for i, s in enumerate(lines) if re.match(rf"^{re.escape(section)}:\s*(#.*)?$", s)),
        None,
    )
    if head is None:
        out = lines + [f"{section}:\n", f"  {key}: {flow}\n"]
    else:
        end = _block_end(lines, head, 1)
        body = [s for s in lines[head + 1 : end] if s.strip() and not s.lstrip().startswith("#")]
        ind = min((len(s) - len(s.lstrip(" ")) for s in body), default=2) or 2
        pad = " " * ind
        at = next(
            (i for i in range(head + 1, end) if re.match(rf"^{pad}{re.escape(key)}:", lines[i])),
            None,
        )
        new = [f"{pad}{key}: {flow}\n"]
        if at is None:
            out = lines[:end] + new + lines[end:]
        else:
            stop = _block_end(lines, at, ind)
            # the comment lines at the block's end are the next key's: they stay
            while stop > at + 1 and (
                not lines[stop - 1].strip() or lines[stop - 1].lstrip().startswith("#")
            ):
                stop -= 1
            out = lines[:at] + new + lines[stop:]
    result = "".join(out)
    want = yaml.safe_load(text) or {}
    if not isinstance(want.get(section), dict):
        want[section] = {}
    want[section][key] = value
    if yaml.safe_load(result) != want:
        raise ParamsError(f"params.yaml: could not set `{section}.{key}` in place; edit it by hand")
    return result


# --------------------------------------------------------------------------------------
# recordings/<recording>/dvc.yaml: each recording's stages, written from the template
# --------------------------------------------------------------------------------------

GENERATED_HEADER = (
    "# Written by `python -m pipeline.tools.recordings --write` from {template}:\n"
    "# edit that file and rerun the command, not this one.\n"
)


_PLAIN_PATH = re.compile(r"^[A-Za-z0-9._/-]+$")


def recording_dvcyaml_text(template_text: str, name: str, campaign: str) -> str:
    """recordings/<name>/dvc.yaml: the template's stages with ${recording} written out as
    ``name`` and ${data.campaign} as ``campaign`` (params.yaml's `data.campaign`).

    The template's own comment header is dropped; the stages run in the repository root
    (their `wdir: ../..`). Both are written out rather than filled in by DVC (`vars:`): DVC
    would parse params.yaml once per recording for the campaign, and interpolating every
    recording's file took about a sixth of building the DAG of a hundred recordings;
    check_inputs refuses files written for another campaign anyway. A recording's name is
    letters, digits, '.', '_' and '-' (recordings.py), so it reads as plain YAML text."""
    start = template_text.find("\nstages:\n")
    if start < 0:
        raise ParamsError(f"{paths.RECORDING_STAGES_TEMPLATE}: no top-level `stages:` block")
    campaign = str(campaign).rstrip("/")
    if not _PLAIN_PATH.match(campaign):
        raise ParamsError(
            f"params.yaml: `data.campaign` {campaign!r} must be a plain path (letters, digits, "
            "'.', '_', '-', '/'): it is written into each recordings/<rec>/dvc.yaml"
        )
    body = template_text[start + 1 :].replace("${data.campaign}", campaign)
    other = sorted(set(re.findall(r"\$\{([^}]*)\}", body)) - {"recording"})
    if other:
        raise ParamsError(
            f"{paths.RECORDING_STAGES_TEMPLATE}: only ${{recording}} and ${{data.campaign}} are "
            f"filled in, not {other}"
        )
    check_names([name], "params.yaml: `data.recordings`")  # written out unquoted below
    header = GENERATED_HEADER.format(template=paths.RECORDING_STAGES_TEMPLATE)
    return header + body.replace("${recording}", name)


def _template(root: Path) -> str:
    path = root / paths.RECORDING_STAGES_TEMPLATE
    if not path.is_file():
        raise ParamsError(f"{path}: missing (run this in the repository that holds dvc.yaml)")
    return path.read_text()


def _stage_dirs(root: Path) -> dict[str, Path]:
    """recordings/<name>/ folders under ``root`` that hold a dvc.yaml."""
    base = root / paths.RECORDINGS_DIR
    if not base.is_dir():
        return {}
    return {d.name: d for d in sorted(base.iterdir()) if (d / "dvc.yaml").is_file()}


def recording_stages_diff(
    root: str | Path, names: list[str], campaign: str
) -> dict[str, list[str]]:
    """What recordings/ under ``root`` lacks for ``names`` of ``campaign``: missing, stale (not
    what the template gives) and extra (a recording no longer listed) dvc.yaml files."""
    root = Path(root)
    template = _template(root)
    have = _stage_dirs(root)
    missing = [n for n in names if n not in have]
    stale = [
        n
        for n in names
        if n in have
        and (have[n] / "dvc.yaml").read_text() != recording_dvcyaml_text(template, n, campaign)
    ]
    extra = sorted(set(have) - set(names))
    return {"missing": missing, "stale": stale, "extra": extra}


def write_recording_stages(
    root: str | Path, names: list[str], campaign: str
) -> dict[str, list[str]]:
    """Bring recordings/ under ``root`` in step with ``names`` of ``campaign``: write each
    missing or stale dvc.yaml, and remove the dvc.yaml and dvc.lock of a recording no longer
    listed (its folder too when nothing else is left in it). Returns what changed, as
    recording_stages_diff.
    """
    root = Path(root)
    check_names(list(names), "params.yaml: `data.recordings`")
    template = _template(root)
    diff = recording_stages_diff(root, names, campaign)
    for n in diff["missing"] + diff["stale"]:
        out = root / paths.RECORDING_DVCYAML.format(recording=n)
        out.parent.mkdir(parents=True, exist_ok=True)
        write_text(recording_dvcyaml_text(template, n, campaign), out)
    for n in diff["extra"]:
        d = root / paths.RECORDINGS_DIR / n
        for f in ("dvc.yaml", "dvc.lock"):
            (d / f).unlink(missing_ok=True)
        if not any(d.iterdir()):
            d.rmdir()
    return diff


def check_recording_stages(root: str | Path, names: list[str], campaign: str) -> None:
    """Refuse recordings/ out of step with ``names`` of ``campaign`` (checked where the DAG is:
    a root that holds the template; a stage run with another --out-root has none)."""
    root = Path(root)
    if not (root / paths.RECORDING_STAGES_TEMPLATE).is_file():
        return
    diff = recording_stages_diff(root, names, campaign)
    parts = [f"{k}: {v}" for k, v in diff.items() if v]
    if parts:
        raise ParamsError(
            f"{root / paths.RECORDINGS_DIR}: the per-recording dvc.yaml files are out of step "
            f"with `data.recordings`, `data.campaign` and {paths.RECORDING_STAGES_TEMPLATE} ("
            + "; ".join(parts)
            + f"). Run `{FIX_COMMAND}`"
        )
