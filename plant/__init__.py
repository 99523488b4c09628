"""The plant: the hand-eye system's geometry, kinematics and its PyBullet simulation."""

import importlib.util

#: The renderer of a lean, flat scene when none is asked for: "compiled" (windows drawn by
#: :mod:`lvs.plant.raster`, full frames by TinyRenderer) where numba is importable, else "tiny".
DEFAULT_RENDERER = "compiled" if importlib.util.find_spec("numba") else "tiny"
