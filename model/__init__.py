"""The model layer: the mathematics the plant and the vision share, importing nothing of the project.

- :mod:`lvs.model.geometry`   Geometry: every parameter of the hand-eye system (SI)
- :mod:`lvs.model.kinematics` eq (1): forward, inverse, Jacobian
- :mod:`lvs.model.neck`       eq (1)-(2) with the neck: its rotation, binocular coordinates
- :mod:`lvs.model.camera`     CameraParameters, the one pinhole camera model (ViSP's px, py, u0,
                              v0, kud, kdu); camera poses and projection; the pixel
                              normalisation of eq (8)
- :mod:`lvs.model.binocular`  eq (2)-(4) binocular coordinates, T of eq (8), e_V
- :mod:`lvs.model.frames`     Sigma_0 and the simulator's z-up world
"""
