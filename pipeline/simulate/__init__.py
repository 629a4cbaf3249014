"""Campaign simulator: writes raw/simulated/ exactly per DATA_FORMATS.md (stage `simulate`)."""

from pipeline.simulate.core import simulate

__all__ = ["simulate"]
