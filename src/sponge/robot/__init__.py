"""Taking a plan to a real robot: the Franka Panda's kinematics and the trajectory export."""
