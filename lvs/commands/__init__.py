"""The ``lvs`` subcommands, one module each (``HELP``, ``add_arguments(p)`` and ``run(args)``).

A command module imports what its ``run`` needs inside ``run``, not at its top: building the
parser imports every command module, so an import at the top would load what the commands
run (the episode stack with scipy, PyBullet, OpenCV, matplotlib) for ``lvs --help`` and for
every usage error too. Each such import is marked ``# import cost: see lvs.commands``; the
import times behind the rule are in docs/decisions.md.
"""

from __future__ import annotations

import argparse

from lvs.runtime.readout import SUPERSAMPLE


def add_camera_options(p) -> None:
    """``--render`` and ``--supersample``: how the cameras are read, alike for every command
    that renders (servo, record, sweep)."""
    p.add_argument("--render", choices=["windows", "full"], default=None,
                   help="windows around the markers (default) or full frames")
    p.add_argument("--supersample", type=_supersample, default=None, metavar="K",
                   help=f"k x k supersampling of the windows, 1 to 16 (default {SUPERSAMPLE}; 1 = plain "
                        "pixels)")


def resolve_camera_options(args) -> None:
    """``--render`` and ``--supersample`` with their defaults filled in, and
    ``args.readout_given``: whether either was given, so that a plant whose cameras cannot read
    that way refuses it (:func:`lvs.runtime.perception.readout_for`) instead of ignoring it."""
    if hasattr(args, "readout_given"):  # resolved already
        return
    args.readout_given = args.render is not None or args.supersample is not None
    args.render = args.render or "windows"
    args.supersample = args.supersample or SUPERSAMPLE


def _supersample(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        k = 0
    if not 1 <= k <= 16:
        raise argparse.ArgumentTypeError(f"{text}: use 1 to 16")
    return k


def add_camera_file_option(p, default: str = "the pinhole model of the geometry's focal length, "
                           "sensor and resolution") -> None:
    """``--camera CAM.json``: the intrinsics the vision believes (``lvs calibrate-camera``'s file);
    ``default`` says what is used without it."""
    p.add_argument("--camera", metavar="CAM.json", default=None,
                   help="camera intrinsics px, py, u0, v0 (and kud, kdu) the vision believes, "
                        f"from lvs calibrate-camera (default: {default})")


def load_camera_file(args, resolution=None):
    """The :class:`lvs.model.camera.CameraParameters` of ``--camera``, or None; with
    ``resolution`` (w, h) the file must be of that image size."""
    if getattr(args, "camera", None) is None:
        return None
    from lvs.model.camera import CameraParameters  # import cost: see lvs.commands

    cam = CameraParameters.from_json(args.camera)
    if resolution is not None and (cam.width, cam.height) != tuple(int(x) for x in resolution):
        raise ValueError(f"--camera {args.camera}: calibrated at {cam.width}x{cam.height}, the images "
                         f"are {int(resolution[0])}x{int(resolution[1])}; calibrate at that resolution")
    return cam


IMAGING_SET_HELP = ("exposure_ms, light, read_noise_e, full_well_e, gain_dn_per_e, bits, kud, "
                    "vignetting, blur_samples, noise (0/1), qe, dark_e")


def add_imaging_options(p) -> None:
    """``--imaging`` and ``--background``: the cameras' imaging model, alike for servo and record
    (parsed by :func:`imaging_from_args` with the imaging keys of ``--set``)."""
    p.add_argument("--imaging", choices=["ideal", "realistic"], default="ideal",
                   help="the cameras: ideal (rendered colours) or realistic (a typical 1/3-inch "
                        "CMOS at 30 fps: noise, exposure blur, distortion, vignetting; "
                        "lvs.model.imaging; default ideal)")
    p.add_argument("--background", metavar="IMAGE",
                   help="a backdrop at infinity behind the scene: an image file, or 'texture'")


def imaging_from_args(args) -> tuple:
    """``(imaging or None, background or None, geometry_sets)``: the imaging model of
    ``--imaging`` with the imaging keys of ``--set`` applied (None when ideal), the checked
    ``--background``, and the ``--set`` items left for the geometry."""
    from lvs.model.imaging import IMAGING_KEYS, PRESETS  # import cost: see lvs.commands

    imaging_sets = [x for x in args.set if x.partition("=")[0] in IMAGING_KEYS]
    imaging = PRESETS[args.imaging].with_overrides(imaging_sets)
    if args.background and args.background != "texture":
        from lvs.vision.synthetic import backdrop  # import cost: see lvs.commands
        try:
            backdrop(args.background)
        except OSError as exc:
            raise ValueError(f"--background {exc}; give an image file or 'texture'") from None
    rest = [x for x in args.set if x not in imaging_sets]
    return (None if imaging.is_ideal else imaging), args.background, rest


def add_plant_options(p, default: str = "sim") -> None:
    """``--plant``, ``--plant-arg`` and ``--markers``: which plant a command runs on, alike for
    servo, record, learn and sweep (parsed by :func:`plant_from_args`); ``default`` the plant
    without ``--plant``."""
    p.add_argument("--plant", metavar="sim|kinematic|MODULE:FACTORY", default=default,
                   help=f"the plant (default {default}): sim (PyBullet), kinematic (model cameras reporting "
                        "marker centres) or your own factory, called as FACTORY(*, joints, "
                        "camera_angles, target, **plant_args), e.g. examples.opencv_plant:make")
    p.add_argument("--plant-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword argument of the plant's factory, a string (repeatable)")
    p.add_argument("--markers", metavar="FILE.json",
                   help='what the trackers look for: {"hand": {"shape": "sphere", "color": [R, G, B], '
                        '"diameter_mm": 16}, "target": {"shape": "ring", "color": [R, G, B], '
                        '"inner_mm": 33, "outer_mm": 47}, "background": [R, G, B]} '
                        "(default: the plant's own, else red sphere and green ring)")


def plant_from_args(args):
    """``(PlantSpec, Markers or None)`` of ``--plant``, ``--plant-arg`` and ``--markers``, checked
    now (the module imports, the file parses): one line and exit 2 otherwise."""
    from lvs.model.markers import Markers  # import cost: see lvs.commands
    from lvs.plant.factory import parse_plant  # import cost: see lvs.commands

    plant = parse_plant(getattr(args, "plant", None), getattr(args, "plant_arg", ()))
    path = getattr(args, "markers", None)
    return plant, (Markers.load(path) if path else None)
