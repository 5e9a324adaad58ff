"""Drive signals shared by the identification tests: a seeded, smooth torque profile and the rest state it starts from."""

from __future__ import annotations

import numpy as np

START = {"initial_state": [0.3, 1.0, 0.0, 0.0], "target": [0.0, 1.0]}


def torque_sequence(n: int, seed: int) -> np.ndarray:
    """A smooth, seeded torque profile (N m) like a steering cycle's: a few sines of random phase."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    amplitudes, frequencies, phases = rng.uniform(0.3, 1.5, 3), rng.uniform(0.5, 3.0, 3), rng.uniform(0, 2 * np.pi, 3)
    return np.sum(amplitudes * np.sin(2 * np.pi * frequencies * t[:, None] + phases), axis=1)
