"""Wire-level device emulators for tests: an OpenCR Protocol 2.0 slave and an LDS-01 stream, each on
a pseudo-terminal (``os.openpty``) so the real dynamixel-sdk and pyserial code paths run against them.

Import the submodules directly (``navgym.real.emulators.opencr_emulator`` ...); nothing is imported here.
"""
