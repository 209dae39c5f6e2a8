"""The paper's integrator block between the velocity-form NMPC and the actuators."""

from __future__ import annotations

import numpy as np

from controller.floats import clip
from controller.nmpc import NmpcSettings


class CommandIntegrator:
    """delta_c, tau_c integrated from the NMPC rates at the plant rate.

    The NMPC's input u is held (zero-order hold) for one controller sample and
    integrated every plant step, which is exactly what the velocity-form model
    predicts (delta_c ramps linearly within a sample). The result is clipped to
    the NMPC's own actuator bounds so a fallback step can never leave them.
    """

    # Python floats, not numpy 2-vectors: the same operations (controller.floats.clip is
    # np.clip), ~3 us a sample instead of ~30 (tests/test_fast_paths.py pins the bits)
    def __init__(self, settings: NmpcSettings, steer_wheel_rad: float, throttle_pct: float):
        self._lo = (-float(settings.max_steer_wheel_rad),
                    float(settings.min_terminal_throttle_pct))
        self._hi = (float(settings.max_steer_wheel_rad), float(settings.max_throttle_pct))
        self.set(steer_wheel_rad, throttle_pct)

    def set(self, steer_wheel_rad: float, throttle_pct: float) -> None:
        self._steer, self._throttle = float(steer_wheel_rad), float(throttle_pct)

    @property
    def value(self) -> np.ndarray:
        """[steering-wheel angle, throttle] (a new array)."""
        return np.array([self._steer, self._throttle])

    def integrate(self, rates, dt: float) -> None:
        (lo_s, lo_t), (hi_s, hi_t) = self._lo, self._hi
        self._steer = clip(self._steer + dt * float(rates[0]), lo_s, hi_s)
        self._throttle = clip(self._throttle + dt * float(rates[1]), lo_t, hi_t)

    @property
    def steer_wheel_rad(self) -> float:
        return self._steer

    @property
    def throttle_pct(self) -> float:
        return self._throttle

    def hold_mid_sample(self, rates, sample_time_s: float) -> tuple[float, float]:
        """Integrate over one sample and return the value at its middle, the one held by
        the actuators: it matches the velocity-form model's linear ramp on average
        (holding the start value would lag by half a sample, the end value lead)."""
        self.integrate(rates, sample_time_s / 2)
        held = (self._steer, self._throttle)
        self.integrate(rates, sample_time_s / 2)
        return held
