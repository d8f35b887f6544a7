"""Reaching goal poses with a trained policy, one after another, from wherever the arm is."""
