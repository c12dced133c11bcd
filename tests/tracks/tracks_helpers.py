"""Synthetic groups for the tracked-trajectories tests (a uniquely named helper module)."""

from __future__ import annotations

import numpy as np


def independent_turners(
    rng: np.random.Generator, n_frames: int, n_ind: int, scale: np.ndarray | float = 0.1
) -> np.ndarray:
    """Turning angles of individuals turning independently: exponential, capped at pi."""
    scale = np.broadcast_to(np.asarray(scale, float), (n_ind,))
    return np.minimum(rng.exponential(1.0, (n_frames, n_ind)) * scale, np.pi)


def walk_from_turns(rng: np.random.Generator, phi: np.ndarray, speed: float = 1.0) -> np.ndarray:
    """Positions (T+1, N, 2) of walkers turning by +-phi each frame at constant speed."""
    sign = rng.choice([-1.0, 1.0], size=phi.shape)
    theta = np.cumsum(sign * phi, axis=0)
    steps = speed * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    return np.concatenate([np.zeros((1, phi.shape[1], 2)), np.cumsum(steps, axis=0)], axis=0)


def planted_leader_turns(rng: np.random.Generator, n_frames: int, n_ind: int) -> np.ndarray:
    """Background independent turns, plus cascades that individual 0 starts a frame early."""
    phi = independent_turners(rng, n_frames, n_ind, scale=0.1)
    for e in np.flatnonzero(rng.random(n_frames - 12) < 0.01):
        phi[e, 0] = 1.5
        for j in range(1, n_ind):
            if rng.random() < 0.7:
                phi[e + rng.integers(1, 8), j] = 1.5  # followers react 1 to 7 frames later
    return phi
