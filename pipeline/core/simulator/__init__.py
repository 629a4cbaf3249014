"""Campaign simulator: writes a campaign exactly per DATA_FORMATS.md (stage `simulate`)."""
