"""The terrain selector's simulated data and training (``exo-sim train-terrain``).

The run-time selector itself is :mod:`exo_controller.core.terrain_selector` (numpy only).
"""
