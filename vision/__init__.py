"""The eyes: camera model, blob tracker, stereo features, binocular coordinates, smoother, test frames.

- :mod:`vision.camera`     CameraParameters (px, py, u0, v0), stereo_poses, project
- :mod:`vision.blob`       BlobTracker (vpDot2-like, colour coverage), Blob, FeatureLostError,
                           sphere and ring centres under perspective, read_image
- :mod:`vision.stereo`     StereoTracker: hand and target in both eyes -> I = (X^L, X^R, Y^L, Y^R)
- :mod:`vision.binocular`  eqs (2)-(4), T of eq (8)
- :mod:`vision.smoother`   FeatureSmoother (filterpy constant-velocity Kalman), rts_smooth
- :mod:`vision.synthetic`  anti-aliased test frames with exactly known centres
"""
