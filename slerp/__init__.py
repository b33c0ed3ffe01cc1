"""SLeRP placement: from one human demonstration to 6-DoF placements in the robot's view."""
