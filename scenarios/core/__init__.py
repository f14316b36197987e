"""The core model of the lot, pure maths and data (no pybullet): geometry, the lot's slots,
a scene per seed, the vehicle, moving agents, light conditions and weather, the goal judge
and the one clock."""
