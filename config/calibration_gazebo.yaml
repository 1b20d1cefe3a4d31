# Sensor model of the simulated camera of the thesis' Gazebo world (config/worlds/gazebo_sim.yaml):
# the simulated camera has no bias, so the correction surfaces are the identity (x' = x, z' = z),
# and its error is pixel-level: a std dev of 1 mm per metre across and 2 mm per metre along the
# line of sight. Same keys and conventions as calibration_thesis.yaml.
description: Simulated (Gazebo-like) camera without bias; pixel-level noise.
polyX: [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
polyZ: [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
polyX_dev: [0.0, 0.001, 0.0]
polyZ_dev: [0.0, 0.002, 0.0]
sigma_y: 0.01
sigma_floor: 0.001
