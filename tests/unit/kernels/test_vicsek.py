"""One Vicsek step of every variant against a direct NumPy O(N^2) oracle fed the same noise.

The oracle follows docs/concepts/model.md ("One step") literally (angles, arctan2, minimum
image by rounding, every pair tested), sharing nothing with the kernel but the
random numbers (drawn through the public ``uniforms``/``perturbation_delta``
functions, themselves checked in ``tests/unit/kernels/test_rng.py``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cascadesweep.catalogue import N_TURNING_BINS
from cascadesweep.kernels.rng import STREAM_NOISE, uniforms
from cascadesweep.kernels.vicsek import perturbation_delta, switching_leader_id
from cascadesweep.model import Simulation, SimulationParams, Variant

TOL = 1e-12


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def oracle_step(params, x, y, theta, leader, step):
    """One step in particle-id order.

    Returns x, y, theta, the leader and phi (turning angles, NaN for the leader).
    """
    n = x.shape[0]
    L = float(params.L)
    variant = params.variant
    theta = theta.copy()
    w = params.leader_weight
    perturbed = variant in (
        Variant.PERTURBED_LEADER,
        Variant.SHORT_RANGE_LEADER,
        Variant.SWITCHING_LEADER,
    )
    if perturbed and (step - params.warmup) % params.perturb_every == 0:
        if variant is Variant.SWITCHING_LEADER:
            leader = int(switching_leader_id(params.seed, step, n))
        amp = -1.0 if params.perturb_amplitude is None else params.perturb_amplitude
        theta[leader] = wrap(theta[leader] + perturbation_delta(params.seed, step, amp))
    has_leader = variant is not Variant.STANDARD
    dx = x[None, :] - x[:, None]
    dy = y[None, :] - y[:, None]
    dx -= L * np.round(dx / L)
    dy -= L * np.round(dy / L)
    near = dx**2 + dy**2 <= params.R**2  # near[i, j]: j is a neighbour of i (i itself too)
    weights = np.ones(n)
    vx = np.zeros(n)
    vy = np.zeros(n)
    for i in range(n):
        mask = near[i].copy()
        wi = weights.copy()
        if has_leader:
            mask[leader] = False
            if variant is not Variant.SHORT_RANGE_LEADER or near[i, leader]:
                mask[leader] = True
                wi[leader] = w
        vx[i] = np.sum(wi[mask] * np.cos(theta[mask]))
        vy[i] = np.sum(wi[mask] * np.sin(theta[mask]))
    xi = 2.0 * uniforms(params.seed, STREAM_NOISE, step, n) - 1.0
    new_theta = wrap(np.arctan2(vy, vx) + params.eta * np.pi * xi)
    if has_leader:
        new_theta[leader] = theta[leader]
    # the moving heading: e(t) (the paper's Eq. 1) or e(t+1); the leader's e(t+1) is the
    # heading it keeps, so it moves the same under both
    moving = new_theta if params.position_update == "new" else theta
    new_x = np.mod(x + params.v0 * np.cos(moving), L)
    new_y = np.mod(y + params.v0 * np.sin(moving), L)
    phi = np.abs(wrap(new_theta - theta))
    if has_leader:
        phi[leader] = np.nan
    return new_x, new_y, new_theta, leader, phi


def kernel_arrays(sim: Simulation):
    """Kernel state back in particle-id order."""
    order = np.argsort(sim.ids)
    return sim.x[order], sim.y[order], np.arctan2(sim.s, sim.c)[order], sim.c[order], sim.s[order]


def configuration(rng, n, L, leader_near_edge=True):
    """Random particles plus clusters straddling the box edges and corners, and a leader
    placed so that some followers have it within R and others do not."""
    x = rng.uniform(0, L, n)
    y = rng.uniform(0, L, n)
    k = n // 6
    x[:k] = rng.uniform(-0.6, 0.6, k) % L  # straddling x = 0 / L
    y[k : 2 * k] = rng.uniform(-0.6, 0.6, k) % L  # straddling y = 0 / L
    x[2 * k : 2 * k + 8] = rng.uniform(-0.4, 0.4, 8) % L  # a corner
    y[2 * k : 2 * k + 8] = rng.uniform(-0.4, 0.4, 8) % L
    if leader_near_edge:
        x[0], y[0] = L - 0.2, 0.3  # the leader near a corner, among the corner cluster
    theta = rng.uniform(-np.pi, np.pi, n)
    return x, y, theta


def hist_of(phi: np.ndarray) -> np.ndarray:
    phi = phi[~np.isnan(phi)]
    b = np.minimum((phi * (N_TURNING_BINS / np.pi)).astype(np.int64), N_TURNING_BINS - 1)
    return np.bincount(b, minlength=N_TURNING_BINS)


def periodic_diff(a, b, period):
    d = np.abs(a - b) % period
    return np.minimum(d, period - d)


VARIANT_CASES = [
    dict(variant="standard"),
    dict(variant="fixed_leader"),
    dict(variant="perturbed_leader"),
    dict(variant="perturbed_leader", perturb_amplitude=2.0),
    dict(variant="short_range_leader"),
    dict(variant="switching_leader"),
    dict(variant="perturbed_leader", leader_weight=3.5),
    dict(variant="short_range_leader", leader_weight=0.25),
]


@pytest.mark.parametrize("update", ["current", "new"])
@pytest.mark.parametrize("case", VARIANT_CASES, ids=lambda c: "-".join(map(str, c.values())))
@pytest.mark.parametrize("step", [0, 1])  # step 0 perturbs the leader, step 1 does not
@pytest.mark.parametrize("eta", [0.15, 0.35])  # noise angles within pi/4 take sincos_quarter
def test_one_step_matches_oracle(rng, case, step, eta, update):
    n, L = 300, 16
    thresholds = (0.2, 0.5, 1.5, 2.9)
    params = SimulationParams(
        L=L, rho=n / L**2, eta=eta, warmup=0, steps=10, perturb_every=2,
        thresholds=thresholds, threshold_factors=(), seed=7, position_update=update, **case,
    )  # fmt: skip
    x, y, theta = configuration(rng, n, L)
    sim = Simulation.from_configuration(params, x, y, theta, leader=0, step=step)
    assert sim.advance(1) == 1
    ox, oy, otheta, oleader, phi = oracle_step(params, x, y, theta, 0, step)
    kx, ky, _, kc, ks = kernel_arrays(sim)
    assert np.max(periodic_diff(kx, ox, L)) < TOL
    assert np.max(periodic_diff(ky, oy, L)) < TOL
    assert np.max(np.abs(kc - np.cos(otheta))) < TOL
    assert np.max(np.abs(ks - np.sin(otheta))) < TOL
    if params.has_leader:
        assert sim.leader_id == oleader
    # the streaming reductions see the same turning angles
    expected = [int(np.sum(phi[~np.isnan(phi)] > th)) for th in thresholds]
    assert sim.counts.tolist() == expected
    assert np.array_equal(sim.hist, hist_of(phi))


def test_leader_inside_and_outside_neighbourhoods(rng):
    """The configuration really exercises both cases (else the test above proves little)."""
    n, L = 300, 16
    x, y, _ = configuration(rng, n, L)
    dx = x - x[0]
    dy = y - y[0]
    dx -= L * np.round(dx / L)
    dy -= L * np.round(dy / L)
    inside = np.sum(dx**2 + dy**2 <= 1.0) - 1
    assert 3 <= inside <= n - 3
    # across the periodic corner: some of them are near the leader only by the minimum image
    raw = np.hypot(x - x[0], y - y[0])
    assert np.sum((dx**2 + dy**2 <= 1.0) & (raw > 1.0)) >= 1


@pytest.mark.parametrize("update", ["current", "new"])
@pytest.mark.parametrize(
    "case",
    [dict(variant="standard"), dict(variant="perturbed_leader"), dict(variant="switching_leader")],
    ids=lambda c: c["variant"],
)
def test_many_steps_match_oracle(rng, case, update):
    """Twenty steps with a fast speed (lists rebuilt every other step, cells re-sorted)."""
    n, L = 200, 12
    params = SimulationParams(
        L=L, rho=n / L**2, eta=0.3, v0=0.2, warmup=3, steps=20, perturb_every=5,
        threshold_factors=(2.5,), seed=11, position_update=update, **case,
    )  # fmt: skip
    x, y, theta = configuration(rng, n, L)
    sim = Simulation.from_configuration(params, x, y, theta, leader=0)
    leader = 0
    for step in range(20):
        x, y, theta, leader, _ = oracle_step(params, x, y, theta, leader, step)
        assert sim.advance(1) == 1
        kx, ky, _, kc, ks = kernel_arrays(sim)
        assert np.max(periodic_diff(ky, y, L)) < 1e-9, step
        # errors of ~1e-16 per step can grow where |V| is small; 1e-9 is still far below
        # any neighbour-set change
        assert np.max(periodic_diff(kx, x, L)) < 1e-9, step
        assert np.max(np.abs(kc - np.cos(theta))) < 1e-9, step
        assert np.max(np.abs(ks - np.sin(theta))) < 1e-9, step


def test_zero_alignment_vector_gives_angle_zero():
    """Two particles head-on on top of each other: V = 0, angle(V) = atan2(0, 0) = 0."""
    L = 6
    params = SimulationParams(
        L=L, rho=3 / 36, eta=0.0, variant="standard", warmup=0, steps=2,
        threshold_factors=(), thresholds=(0.1,),
    )  # fmt: skip
    x = np.array([1.0, 1.0, 4.0])
    y = np.array([1.0, 1.0, 4.0])
    theta = np.array([0.0, math.pi, 1.0])
    sim = Simulation.from_configuration(params, x, y, theta)
    # exact unit vectors (cos(pi) in floating point leaves sin(pi) = 1.2e-16)
    for pid, (cv, sv) in enumerate([(1.0, 0.0), (-1.0, 0.0)]):
        slot = int(np.flatnonzero(sim.ids == pid)[0])
        sim.c[slot], sim.s[slot] = cv, sv
    sim.advance(1)
    _, _, ktheta, _, _ = kernel_arrays(sim)
    assert abs(ktheta[0]) < 1e-15 and abs(ktheta[1]) < 1e-15
    assert abs(ktheta[2] - 1.0) < 1e-15


def oracle_neighbours(params, x, y):
    """Mean neighbours within R per particle (self excluded), every pair tested."""
    L = float(params.L)
    dx = x[None, :] - x[:, None]
    dy = y[None, :] - y[:, None]
    dx -= L * np.round(dx / L)
    dy -= L * np.round(dy / L)
    near = dx**2 + dy**2 <= params.R**2
    return (near.sum() - x.shape[0]) / x.shape[0]


@pytest.mark.parametrize("update", ["current", "new"])
def test_neighbour_samples_match_oracle(rng, update):
    """The stationarity probe counts the neighbours of the sampled frames' positions."""
    n, L = 250, 12
    params = SimulationParams(
        L=L, rho=n / L**2, eta=0.3, v0=0.2, warmup=2, steps=12, perturb_every=5,
        sample_every=3, threshold_factors=(2.5,), seed=5, position_update=update,
    )  # fmt: skip
    x, y, theta = configuration(rng, n, L)
    sim = Simulation.from_configuration(params, x, y, theta, leader=0)
    expected = []
    for step in range(params.warmup + params.steps):
        frame = step - params.warmup
        if frame >= 0 and frame % params.sample_every == 0:
            kx, ky, *_ = kernel_arrays(sim)  # positions at the start of the sampled step
            expected.append(oracle_neighbours(params, kx, ky))
        assert sim.advance(1) == 1
    got = sim.neighbour_samples()
    assert got.shape == (4,)
    assert np.allclose(got, expected, rtol=0, atol=1e-12)
    assert np.all(got > 0)


def test_position_updates_differ_only_in_positions(rng):
    """One step from the same state: same headings and turns, positions moved by e(t) or e(t+1)."""
    n, L = 200, 12
    out = {}
    x, y, theta = configuration(rng, n, L)
    for update in ("current", "new"):
        params = SimulationParams(
            L=L, rho=n / L**2, eta=0.3, warmup=0, steps=5, perturb_every=5,
            threshold_factors=(2.5,), seed=3, position_update=update,
        )  # fmt: skip
        sim = Simulation.from_configuration(params, x, y, theta, leader=0)
        sim.advance(1)
        out[update] = kernel_arrays(sim)
    cur, new = out["current"], out["new"]
    assert np.array_equal(cur[3], new[3]) and np.array_equal(cur[4], new[4])
    assert np.max(periodic_diff(cur[0], new[0], L)) > 1e-3
