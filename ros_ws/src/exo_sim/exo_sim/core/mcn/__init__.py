"""The muscle control network (MCN).

The muscle-space MLP and the walk with muscles driving the simulated body.
"""
