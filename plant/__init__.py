"""The plants: what a controller may use of a hand-eye system, and the systems that implement it.

- :mod:`lvs.plant.interface`  HandEyePlant, NeckPlant, GroundTruth, Frame: the protocols a plant
                              implements, and the limit rules every plant applies
- :mod:`lvs.plant.sim`        HandEyeSim, the PyBullet hand-eye system (arm, head, cameras)
- :mod:`lvs.plant.scene`      its bodies, their sizes and colours, and marker coverage by colour
- :mod:`lvs.plant.render`     its full frames and windows by PyBullet's renderers
- :mod:`lvs.plant.raster`     its marker windows by a compiled rasteriser (TinyRenderer's rules)
- :mod:`lvs.plant.bullet`     PyBullet imported quietly, and the simulator's client
- :mod:`lvs.plant.kinematic`  KinematicPlant: ideal velocity tracking, model cameras, no images
- :mod:`lvs.plant.pacing`     Paced: any plant stepped at wall-clock rate
"""

#: The renderer of a lean, flat scene when none is asked for: "compiled" (windows drawn by
#: :mod:`lvs.plant.raster`, full frames by TinyRenderer). "tiny" (TinyRenderer for everything)
#: and "egl" stay options (``lvs servo --renderer``, ``benchmarks/render.py``).
DEFAULT_RENDERER = "compiled"
