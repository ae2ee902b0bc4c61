"""Contact models: for a cloud and K candidate contacts (index, yaw), which points does the sponge touch?

All models answer through ``ContactModel.predict`` with a (K, N) array of probabilities, so the
planner can take any of them: the learned nets (local patch, the paper's PointNet), a rigid
footprint baseline, or the physics itself as an oracle.
"""
