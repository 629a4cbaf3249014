"""Recordings out, review exports and live serving (Foxglove)."""
