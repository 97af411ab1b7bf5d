"""Walking a trained human policy.

The fixed-task runner, single and batch walks, their summaries, bag output and node I/O helpers.
"""
