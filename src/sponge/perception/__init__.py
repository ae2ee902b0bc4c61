"""What a sensor sees: the virtual depth camera and the point cloud."""
