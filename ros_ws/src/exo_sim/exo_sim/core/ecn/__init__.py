"""The exoskeleton control network (ECN).

Simulated training data, the fitting primitives, the training loop, the distillation of a seed
ensemble and the terrain-by-seed grid.
"""
