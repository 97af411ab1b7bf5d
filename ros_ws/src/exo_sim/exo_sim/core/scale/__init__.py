"""Running work in parallel.

Worker processes, the job map, environment groups for PPO rollouts, the VecEnv and the Ray
backend.
"""
