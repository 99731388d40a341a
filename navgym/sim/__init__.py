"""Simulators: PyBullet (``client``, ``scene``, ``robot``, ``lidar``, ``backend``: the only importers of
pybullet in navgym, imported only by name so ``import navgym.sim`` stays light) and the kinematic fake
(``kinematic`` + its numba ray caster ``fast_raycast``); ``factory.make_backend`` builds either by name."""
