"""The model inputs the pipeline knows, named once: the paper's five (schema.FEATURES), the
derived ones (computed in core.dataset.features, which says what each one is), the named sets
`train.features` and `baselines.features` accept, and their check. params validates against
these, so they sit in base, below every package that computes an input.
"""

from __future__ import annotations

from pipeline.core.base.schema import FEATURES

EXTRA_FEATURES: tuple[str, ...] = (
    "height",
    "ego_doppler",
    "range",
    "time_in_window",
    "height_above_terrain",
    "revisits",
)
# the inputs that need the host's pose (its flight log): a model on them needs --campaign
POSE_FEATURES: frozenset[str] = frozenset(
    {"height", "ego_doppler", "height_above_terrain", "revisits"}
)
ALL_FEATURES: tuple[str, ...] = FEATURES + EXTRA_FEATURES

FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "paper": FEATURES,
    "paper+height": FEATURES + ("height",),
    "paper+ego_doppler": FEATURES + ("ego_doppler",),
    "paper+range": FEATURES + ("range",),
    "paper+time": FEATURES + ("time_in_window",),
    "paper+terrain": FEATURES + ("height_above_terrain",),
    "paper+height+terrain": FEATURES + ("height", "height_above_terrain"),
    "paper+revisits": FEATURES + ("revisits",),
    "paper+height+revisits": FEATURES + ("height", "revisits"),
    "paper+height+terrain+revisits": FEATURES + ("height", "height_above_terrain", "revisits"),
    "all": ALL_FEATURES,
}


def resolve_features(spec: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """A set name (FEATURE_SETS) or a list of feature names -> the ordered feature tuple."""
    if isinstance(spec, str):
        if spec not in FEATURE_SETS:
            raise ValueError(
                f"train.features: unknown feature set {spec!r}; expected one of "
                f"{list(FEATURE_SETS)} or a list of names from {list(ALL_FEATURES)}"
            )
        return FEATURE_SETS[spec]
    names = tuple(spec)
    unknown = [n for n in names if n not in ALL_FEATURES]
    if unknown or not names:
        raise ValueError(
            f"train.features: unknown feature names {unknown} (or an empty list); "
            f"expected names from {list(ALL_FEATURES)}"
        )
    if len(set(names)) != len(names):
        raise ValueError(f"train.features: {list(names)} names a feature twice")
    return names
