"""Fixtures for the tracked-trajectories tests: real data locations and synthetic groups."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
TREX_LOCUSTS = (REPO / ".." / "shared" / "data" / "trex-locusts-15").resolve()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240517)


@pytest.fixture(scope="session")
def trex_locusts() -> Path:
    """The shared TRex export (15 locusts); skipped where the shared folder is absent."""
    if not TREX_LOCUSTS.is_dir() or not list(TREX_LOCUSTS.glob("*.npz")):
        pytest.skip(f"shared TRex data not found at {TREX_LOCUSTS} (needs <repo>/../shared/data)")
    return TREX_LOCUSTS


@pytest.fixture(scope="session")
def trajectorytools_data() -> Path:
    """The example trajectories bundled with trajectorytools (optional test dependency)."""
    tt = pytest.importorskip("trajectorytools", reason="trajectorytools (test extra) not installed")
    data = Path(tt.__file__).resolve().parent / "data"
    if not (data / "test_trajectories_idtrackerai.npy").exists():
        pytest.skip(f"trajectorytools has no bundled data in {data}")
    return data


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
