"""Dishes: parametric families, loaded meshes, convex decomposition."""
