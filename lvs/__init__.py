"""binocular-lvs: Linear Visual Servoing (Mitsuda et al.) on a simulated humanlike hand-eye system.

One import name, rooms by job (``docs/architecture.md``): :mod:`lvs.model` (geometry, eq (1)-(4),
the camera model), :mod:`lvs.plant` and :mod:`lvs.vision` on it, :mod:`lvs.runtime` (perception,
the run log, faults), :mod:`lvs.calibration`, :mod:`lvs.servo` (the controller and its loop),
:mod:`lvs.studies` (the paper's experiments, sweeps, bench, video) and :mod:`lvs.cli`.
"""

from pathlib import Path as _Path

# Installed, the rooms are subfolders of this package (pyproject's package-dir mapping). In a
# checkout they are the repository's top folders, beside this one: look for them there too, so
# that `python -m lvs.cli` and the tests run from the checkout without an install.
if not (_Path(__file__).parent / "model").is_dir():
    __path__.append(str(_Path(__file__).resolve().parent.parent))
