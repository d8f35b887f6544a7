"""Replay storage and hindsight relabelling (a buffer concern, not an algorithm)."""
