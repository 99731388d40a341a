"""The physical TurtleBot3: OpenCR (dynamixel-sdk, Protocol 2.0) and LDS-01 (pyserial) drivers behind
the same :class:`~navgym.robot.backend.RobotBackend` interface as the simulators.

This is the only package that imports ``dynamixel_sdk`` and ``serial``, and it does so inside its
modules (``opencr``, ``lds01``, ``backend``), never here: ``import navgym.real`` stays light.
``navgym.real.emulators`` holds wire-level OpenCR and LDS-01 emulators on pseudo-terminals for tests.
"""
