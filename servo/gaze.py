"""Gaze control from image features only, and the unmeasured camera-turning disturbance.

:class:`GazeControl` turns the cameras so that each fixates the midpoint of hand and target:
a proportional law on the normalised image midpoint, per camera for pan, common for the
tilt. It reads only the features of a :class:`lvs.servo.task.Measurement`, never the arm law,
the camera angles or the joints. :class:`GazeOff` holds the cameras still. :class:`NeckGaze`
adds the neck: the eyes centre hand and target as fast as before, the neck turns slowly to
bring the mean pan back to the middle of the pans' range (and the eyes counter-turn by the
neck's rate, as a vestibulo-ocular reflex does), so that hand and target stay in view beyond
the pans' limits. A gaze block's ``neck_rate(m)`` is the neck's command; the loop sends it to
a plant with a neck (:class:`lvs.plant.interface.NeckPlant`).
:class:`CameraTurn` is a sinusoidal pan disturbance that the loop adds on top and no law
is told about (the paper's Sec 5.3: cameras turned by hand at about 1 Hz).

Signs (those of :mod:`lvs.model.binocular`): a positive pan turns the optical axis to +x, a
positive tilt to +y (down); a point right of the image centre (x > 0) is fixated by a
positive pan, one below it (y > 0) by a positive tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lvs.model.camera import CameraParameters
from lvs.servo.laws import normalised
from lvs.servo.task import Measurement, saturate, saturate_rows

__all__ = ["GazeControl", "GazeOff", "NeckGaze", "CameraTurn", "CameraTurns"]


class GazeControl:
    """Fixate the hand-target midpoint in both cameras.

    ``alpha_L' = k m_x^L``, ``alpha_R' = k m_x^R``, ``alpha_D' = k (m_y^L + m_y^R)/2``, where
    ``m = (I_hand + I_target)/2`` in normalised coordinates, then the vector is scaled down
    (direction kept) so no rate exceeds ``vmax``.

    Parameters
    ----------
    camera : CameraParameters
        Intrinsics for pixel -> normalised coordinates.
    gain : float
        k [1/s]; k * dt well below 1 (default 4/s at 30 Hz: 0.13 per frame).
    vmax : float
        Largest pan/tilt rate [rad/s].
    """

    def __init__(self, camera: CameraParameters, gain: float = 4.0, vmax: float = 3.0) -> None:
        if not (gain > 0 and vmax > 0):
            raise ValueError(f"GazeControl: gain and vmax must be positive, got {gain}, {vmax}")
        self.camera, self.gain, self.vmax = camera, float(gain), float(vmax)

    def reset(self) -> None:
        """No state."""

    def control(self, m: Measurement) -> np.ndarray:
        """Camera rates ``(alpha_L', alpha_R', alpha_D')`` [rad/s], shape (3,); zero if a
        feature is not finite."""
        if m.batch is not None:
            return self._control_batch(m)
        if not m.features_finite:
            return np.zeros(3)
        hand, target = normalised(m, self.camera)
        # by numbers (the same arithmetic as on arrays): the midpoint, the rates, the cut
        x_l, x_r, y_l, y_r = (0.5 * (h + t) for h, t in zip(hand.tolist(), target.tolist(), strict=True))
        w = [self.gain * x_l, self.gain * x_r, self.gain * (0.5 * (y_l + y_r))]
        return saturate(np.array(w), self.vmax)[0]

    def _control_batch(self, m: Measurement) -> np.ndarray:
        """:meth:`control` of a batch, (B, 3): row by row the same numbers."""
        hand, target = normalised(m, self.camera)
        x_l, x_r, y_l, y_r = (0.5 * (hand[:, i] + target[:, i]) for i in range(4))
        w = np.stack([self.gain * x_l, self.gain * x_r, self.gain * (0.5 * (y_l + y_r))], axis=-1)
        w = saturate_rows(w, self.vmax)[0]
        return np.where(m.features_finite[:, None], w, 0.0)


class GazeOff:
    """Cameras held still."""

    def reset(self) -> None:
        """No state."""

    def control(self, m: Measurement) -> np.ndarray:
        """Zero rates, shape (3,) (a batch: (B, 3))."""
        return np.zeros(3) if m.batch is None else np.zeros((m.batch, 3))


class NeckGaze:
    """Eyes and neck together: fast eyes, a slow neck that re-centres the pans.

    ``zeta' = k_n (alpha_L + alpha_R)/2`` (cut at ``vmax``) turns the neck towards where the
    eyes look, and the eyes get ``eyes.control(m) - (zeta', zeta', 0)``: the neck's turn is
    taken off the pans so that the fixation does not move, and the pans drift back towards 0
    with the neck's time constant ``1/k_n``. Only the image features (through ``eyes``) and the
    camera encoders are read; zero neck rate when either is not finite.

    Parameters
    ----------
    eyes : GazeControl
        The eyes' fixation law (k = 4/s by default: a time constant of 0.25 s).
    gain : float
        k_n [1/s]; much slower than the eyes (default 0.4/s: 2.5 s, ten times the eyes'
        0.25 s, so that the neck does not follow a pan disturbance; docs/decisions.md).
    vmax : float
        Largest neck rate [rad/s].
    """

    def __init__(self, eyes: GazeControl, gain: float = 0.4, vmax: float = 1.0) -> None:
        if not (0 < gain < eyes.gain and vmax > 0):
            raise ValueError(f"NeckGaze: need 0 < gain < the eyes' gain {eyes.gain} and vmax > 0, "
                             f"got {gain}, {vmax}")
        self.eyes, self.gain, self.vmax = eyes, float(gain), float(vmax)

    def reset(self) -> None:
        """No state."""

    def neck_rate(self, m: Measurement) -> float:
        """Neck rate zeta' [rad/s] from the pans of ``m.camera_angles``."""
        a = np.asarray(m.camera_angles, dtype=float)
        if m.batch is not None:  # (B,)
            ok = m.features_finite & np.isfinite(a[:, :2]).all(-1)
            return np.where(ok, np.clip(self.gain * 0.5 * (a[:, 0] + a[:, 1]), -self.vmax, self.vmax), 0.0)
        if not (m.features_finite and np.isfinite(a[:2]).all()):
            return 0.0
        return float(np.clip(self.gain * 0.5 * (a[0] + a[1]), -self.vmax, self.vmax))

    def control(self, m: Measurement) -> np.ndarray:
        """Camera rates ``(alpha_L', alpha_R', alpha_D')`` [rad/s], shape (3,)."""
        z = self.neck_rate(m)
        if m.batch is not None:
            return self.eyes.control(m) - np.stack([z, z, np.zeros_like(z)], axis=-1)
        return self.eyes.control(m) - np.array([z, z, 0.0])


@dataclass(frozen=True)
class CameraTurn:
    """Sinusoidal pan disturbance ``A sin(2 pi f t)`` on both pans.

    Parameters
    ----------
    amp_deg : float
        Amplitude A [deg].
    freq_hz : float
        Frequency f [Hz].
    phase : {"in-phase", "opposite"}
        Both pans turn together, or the right one mirrored (vergence changes).
    """

    amp_deg: float
    freq_hz: float
    phase: str = "in-phase"

    def __post_init__(self) -> None:
        if self.phase not in ("in-phase", "opposite"):
            raise ValueError(f"CameraTurn: phase must be 'in-phase' or 'opposite', got {self.phase!r}")
        if not (math.isfinite(self.amp_deg) and math.isfinite(self.freq_hz) and self.freq_hz >= 0):
            raise ValueError(f"CameraTurn: need a finite amplitude and a frequency >= 0, got "
                             f"{self.amp_deg}, {self.freq_hz}")

    @classmethod
    def parse(cls, text: str) -> CameraTurn:
        """``AMP_DEG,FREQ_HZ[,in-phase|opposite]`` (the ``--camera-turn`` argument)."""
        parts = [p.strip() for p in text.split(",")]
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            return cls(float(parts[0]), float(parts[1]), parts[2] if len(parts) == 3 else "in-phase")
        except ValueError:
            raise ValueError(f"--camera-turn {text}: expected AMP_DEG,FREQ_HZ[,in-phase|opposite], "
                             "for example 5,1,opposite") from None

    def describe(self) -> dict:
        """JSON-ready description (deg, Hz) for the log and metrics."""
        return {"amp_deg": self.amp_deg, "freq_hz": self.freq_hz, "phase": self.phase}

    @property
    def _signs(self) -> np.ndarray:
        return np.array([1.0, 1.0 if self.phase == "in-phase" else -1.0, 0.0])

    def angles(self, t: float) -> np.ndarray:
        """Pan offsets ``(dalpha_L, dalpha_R, 0)`` at time t [rad], shape (3,)."""
        return math.radians(self.amp_deg) * math.sin(2 * math.pi * self.freq_hz * t) * self._signs

    def rates(self, t: float) -> np.ndarray:
        """Time derivative of :meth:`angles` [rad/s], shape (3,)."""
        w = 2 * math.pi * self.freq_hz
        return math.radians(self.amp_deg) * w * math.cos(w * t) * self._signs


class CameraTurns:
    """A batch's pan disturbances, one :class:`CameraTurn` or None (no turn) per episode:
    :meth:`rates` (B, 3), each row the single turn's numbers (math's ``radians``, np.cos equal
    to math's)."""

    def __init__(self, turns) -> None:
        self._k = np.array([math.radians(c.amp_deg) * (2 * math.pi * c.freq_hz) if c else 0.0
                            for c in turns])
        self._w = np.array([2 * math.pi * c.freq_hz if c else 0.0 for c in turns])
        self._signs = np.array([c._signs if c else np.zeros(3) for c in turns])

    def rates(self, t: float) -> np.ndarray:
        """:meth:`CameraTurn.rates` of every episode at time t [rad/s], (B, 3)."""
        return (self._k * np.cos(self._w * t))[:, None] * self._signs

    def keep(self, rows) -> None:
        """Keep only the episodes ``rows`` of the batch."""
        self._k, self._w, self._signs = self._k[rows], self._w[rows], self._signs[rows]
