"""The simulation: the pybullet world, the kinematic world, the episode runner, and the EGL
context and probe that the world's renderer plugin needs."""
