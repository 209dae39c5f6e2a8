"""Fast evaluations give what the slow ones gave (speed itself is measured in benchmarks/)."""

from __future__ import annotations

import numpy as np

from controller.supervisor import Supervisor, activation_threshold_function


def test_activation_threshold_on_buffers_is_the_function_call():
    sup = Supervisor()
    f = activation_threshold_function(sup.vehicle, sup.settings.activation_lambda)
    rng = np.random.default_rng(0)
    for v, beta, tau in zip(rng.uniform(1, 40, 500), rng.uniform(-1.5, 1.5, 500),
                            rng.uniform(-100, 100, 500), strict=True):
        assert sup.activation_threshold(v, beta, tau) == float(f(v, beta, tau))
