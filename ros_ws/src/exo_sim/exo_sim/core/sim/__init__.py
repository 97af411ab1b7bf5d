"""The simulated body and its physics.

Anthropometry, the planar MJCF model, the simulator with its exoskeleton delay line, joint
sensors, the reference gait, the speed regulator and the muscle model.
"""
