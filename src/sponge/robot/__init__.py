"""Taking a plan to a real robot: arms' kinematics from their URDFs and the trajectory export."""
