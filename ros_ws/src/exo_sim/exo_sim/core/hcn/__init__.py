"""The human control network (HCN).

The Gymnasium walking environment, its reward spec per reward version, PPO training, the
pickle-free policy files and their publishing.
"""
