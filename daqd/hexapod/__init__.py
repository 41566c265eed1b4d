"""The 18-DoF hexapod: robot description, controller, pybullet world, evaluator pool."""
