"""Checking plans: executing them in the physics, and the benchmark built on that."""
