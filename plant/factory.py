"""Any plant by name: ``--plant sim|kinematic|MODULE:FACTORY`` with ``--plant-arg KEY=VALUE``.

:func:`parse_plant` turns the command line's text into a :class:`PlantSpec` (checked at once:
the module imports and the factory is callable), which is plain data (it crosses process
boundaries in a sweep); :meth:`PlantSpec.build` makes the plant at a start state. A factory is
called as::

    FACTORY(*, joints, camera_angles, target, **plant_args) -> HandEyePlant

with ``joints`` (3,) [rad], ``camera_angles`` (3,) [rad] or None and ``target`` (3,) [m] or
None; ``plant_args`` are the ``--plant-arg`` strings (``--markers`` configures the trackers,
not the plant). Built-in names: ``sim`` (the
PyBullet simulator, built by the episode itself) and ``kinematic``
(:class:`lvs.plant.kinematic.KinematicPlant`, whose cameras report the marker centres).
"""

from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass, field

import numpy as np

__all__ = ["PlantSpec", "PlantOptionError", "parse_plant", "BUILTIN_PLANTS"]

#: Plants the package itself provides.
BUILTIN_PLANTS = ("sim", "kinematic")


class PlantOptionError(ValueError):
    """A ``--plant`` or ``--plant-arg`` that cannot be used (one line, names the option)."""


@dataclass(frozen=True)
class PlantSpec:
    """Which plant, and its factory's keyword arguments.

    Attributes
    ----------
    name : str
        ``"sim"``, ``"kinematic"`` or ``"MODULE:FACTORY"``.
    args : dict of str to str
        ``--plant-arg`` pairs.
    """

    name: str = "sim"
    args: dict = field(default_factory=dict)

    @property
    def builtin_sim(self) -> bool:
        """The PyBullet simulator (the episode builds it)."""
        return self.name == "sim"

    def factory(self):
        """The callable that makes the plant (``sim``: None)."""
        if self.name == "sim":
            return None
        if self.name == "kinematic":
            return None
        return _load(self.name)

    def build(self, geometry, *, joints, camera_angles=None, target=None):
        """The plant at this start state (``sim``: None, the caller builds it)."""
        if self.name == "sim":
            return None
        if self.name == "kinematic":
            from lvs.plant.kinematic import KinematicPlant

            extra = {k: float(v) for k, v in self.args.items() if k in ("noise_px", "dt")}
            unknown = set(self.args) - {"noise_px", "dt"}
            if unknown:
                raise PlantOptionError(f"--plant-arg {sorted(unknown)[0]}: the kinematic plant takes "
                                       "noise_px and dt")
            return KinematicPlant(geometry, joints=joints,
                                  camera_angles=np.zeros(3) if camera_angles is None else camera_angles,
                                  target=target, **extra)
        kwargs = dict(self.args)
        try:
            return self.factory()(joints=np.asarray(joints, dtype=float), camera_angles=camera_angles,
                                  target=target, **kwargs)
        except TypeError as exc:
            raise PlantOptionError(f"--plant {self.name}: the factory refused its arguments ({exc}); "
                                   "it is called as FACTORY(*, joints, camera_angles, target, "
                                   "**plant_args)") from None
        except PlantOptionError:
            raise
        except Exception as exc:  # the plant's own code failed: not an lvs bug
            text = " ".join(str(exc).split()) or "no message"
            raise PlantOptionError(f"--plant {self.name}: the factory raised {type(exc).__name__} "
                                   f"({text}); the error is in the plant's code") from exc

    def describe(self) -> dict:
        return {"name": self.name, "args": dict(self.args)}


def _import_here(module: str):
    """Import ``module`` as ``python -m`` would: the current folder first. The ``lvs`` console
    script's ``sys.path`` starts at its own bin folder, so a plant beside the user's shell
    would not be found by name alone."""
    here = os.getcwd()
    if here not in sys.path and "" not in sys.path:
        sys.path.insert(0, here)
    return importlib.import_module(module)


def _load(name: str):
    module, sep, attr = name.partition(":")
    if not (sep and module and attr):
        raise PlantOptionError(f"--plant {name}: give sim, kinematic or MODULE:FACTORY, "
                               "e.g. examples.opencv_plant:make")
    try:
        mod = _import_here(module)
    except ImportError as exc:
        raise PlantOptionError(f"--plant {name}: cannot import {module} ({exc}) from the current "
                               "folder or PYTHONPATH; run from the folder that holds it") from None
    fn = getattr(mod, attr, None)
    if not callable(fn):
        raise PlantOptionError(f"--plant {name}: {module} has no callable {attr}")
    return fn


def parse_plant(text: str | None, plant_args=()) -> PlantSpec:
    """``--plant`` text and the ``--plant-arg KEY=VALUE`` strings -> a checked :class:`PlantSpec`
    (the one parser every command uses)."""
    name = (text or "sim").strip()
    args: dict[str, str] = {}
    for item in plant_args or ():
        key, sep, value = str(item).partition("=")
        if not sep or not key.strip():
            raise PlantOptionError(f"--plant-arg {item}: expected KEY=VALUE, e.g. period=0.0667")
        if key.strip() in ("joints", "camera_angles", "target"):
            raise PlantOptionError(f"--plant-arg {item}: {key.strip()} comes from the scenario")
        args[key.strip()] = value.strip()
    if name == "sim" and args:
        raise PlantOptionError("--plant-arg: the built-in sim plant takes none (use --set for its geometry)")
    spec = PlantSpec(name, args)
    if name not in BUILTIN_PLANTS:
        spec.factory()  # import and check now, before anything runs
    return spec
