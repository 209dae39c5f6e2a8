"""What a controller receives from a plant, shared by every built-in plant so that a
sensor perturbation means the same on each: [V, beta, r] that are
`latency_s` old (a FIFO of plant-rate samples) plus seeded white noise. The noise
restarts from the seed at every reset, and until the FIFO has filled the delayed
output is the state at reset.
"""

from __future__ import annotations

import collections

import numpy as np


class DelayedNoisySensor:
    """The measurement [V, beta, r] of CommonPlantParams' latency_s and noise_* fields.

    params: a CommonPlantParams (noise_speed_mps, noise_sideslip_rad,
    noise_yaw_rate_radps, latency_s); timestep_s: the plant step; seed: the run's seed
    (the plant's constructor argument). Latency is rounded to whole plant steps.

    Use in a plant: `reset(truth)` in reset(); after every plant step, `if
    sensor.delayed: sensor.record(truth)`; `return sensor.read(truth)` in measure().
    truth is the current [V, beta, r]. read() returns the sample latency_s old (the state
    at reset until the delay has filled) plus N(0, std) noise per channel, drawn from a
    generator seeded with `seed` at every reset: the same seed gives the same noise, and
    the car's motion never depends on it. With every field 0, read() is the truth.
    """

    def __init__(self, params, timestep_s: float, seed: int):
        self.latency_steps = int(round(params.latency_s / timestep_s))
        self._std = np.array([params.noise_speed_mps, params.noise_sideslip_rad,
                              params.noise_yaw_rate_radps])
        self._noisy = bool(self._std.any())  # once: read() runs every sample
        self._seed = seed
        self._rng = np.random.default_rng(self._seed)
        self._fifo: collections.deque = collections.deque(maxlen=self.latency_steps + 1)

    @property
    def delayed(self) -> bool:
        """Whether record() must be called every plant step."""
        return self.latency_steps > 0

    def reset(self, truth: np.ndarray) -> None:
        """Restart the noise from the seed and fill the delay with `truth`."""
        self._rng = np.random.default_rng(self._seed)
        self._fifo.clear()
        if self.delayed:
            self._fifo.extend([np.array(truth, dtype=float)] * (self.latency_steps + 1))

    def record(self, truth: np.ndarray) -> None:
        """Store the state after a plant step (needed only when `delayed`)."""
        self._fifo.append(np.array(truth, dtype=float))

    def read(self, truth: np.ndarray) -> np.ndarray:
        """What the controller measures now: the delayed sample (or truth) plus noise."""
        y = self._fifo[0].copy() if self.delayed else np.array(truth, dtype=float)
        if self._noisy:
            y += self._rng.normal(0.0, 1.0, 3) * self._std
        return y
