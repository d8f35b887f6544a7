"""The reach task for off-the-shelf RL libraries (Gymnasium)."""
