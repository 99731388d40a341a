"""Simulation. ``navgym.sim.worlds`` is pure data; the pybullet modules (``client``, ``scene``,
``robot``, ``lidar``, ``backend``) are the only importers of pybullet in navgym and are imported
only by name, so ``import navgym.sim`` stays light."""
