"""Adaptive Heun integrator in the sheared cell (ersim.dynamics.integrator), with analytic velocity fields."""

import numpy as np
import pytest

from ersim.dynamics.integrator import (
    IntegratorSettings,
    IntegratorState,
    ShearedCellIntegrator,
)
from ersim.geometry import fractional


def affine_shear(positions, strain):
    v = np.zeros_like(positions)
    v[:, 0] = positions[:, 1]
    return v


def test_affine_flow_keeps_fractional_coordinates_across_strain_resets():
    """The cell shears with the flow: spheres carried by u = y e_x keep their fractional coordinates."""
    integ = ShearedCellIntegrator(affine_shear, 10.0, 10.0, 16.0, shear_rate=1.0)
    pos = np.array([[1.0, 1.0, 0.0], [7.5, 4.5, 0.0], [3.0, 8.0, 0.0]])  # y gaps > 2: no passing overlaps
    state = IntegratorState(pos, 0.0, 0.0, 0, 1e-3)
    f0 = fractional(pos, integ.lattice(0.0))
    for t in (0.3, 1.7, 3.25):  # passes several resets at strain +-0.5
        state = integ.advance(state, t)
        assert state.time == t
        assert -0.5 <= state.strain < 0.5
        assert state.strain == pytest.approx(integ.reduce_strain(t), abs=1e-12)
        f = fractional(state.positions, integ.lattice(state.strain))
        # same point of the sheared lattice, up to an integer shift of the (re-based) cell
        lattice_t = integ.lattice(t)
        diff = fractional(state.positions - f0 @ lattice_t, lattice_t)
        assert np.allclose(diff, np.round(diff), atol=1e-9)
        assert np.all((f >= -1e-12) & (f < 1 + 1e-12))


def test_reduce_strain_rectangular_cell():
    integ = ShearedCellIntegrator(affine_shear, 20.0, 10.0, 16.0, shear_rate=1.0)
    assert integ.reduce_strain(0.99) == pytest.approx(0.99)
    assert integ.reduce_strain(1.0) == pytest.approx(-1.0)
    assert integ.reduce_strain(2.5) == pytest.approx(0.5)
    # the two strains give the same lattice points
    a, b = integ.lattice(1.3), integ.lattice(integ.reduce_strain(1.3))
    m = a @ np.linalg.inv(b)
    assert np.allclose(m, np.round(m), atol=1e-12)


def test_second_order_accuracy_on_relaxation():
    """dx/dt = -(x - c): the end-point error falls as the tolerance (error per step ~ dt^2)."""
    centre = np.array([5.0, 5.0, 0.0])

    def relax(positions, strain):
        return -(positions - centre)

    errors = []
    for tol in (1e-4, 1e-6):
        integ = ShearedCellIntegrator(relax, 10.0, 10.0, 16.0, 0.0, IntegratorSettings(tolerance=tol, dt_max=0.5))
        start = np.array([[1.0, 2.0, 0.0]])
        state = integ.advance(IntegratorState(start, 0.0, 0.0, 0, 1e-3), 2.0)
        exact = centre + (start - centre) * np.exp(-2.0)
        errors.append(np.abs(state.positions - exact).max())
    assert errors[0] < 5e-3
    assert errors[1] < errors[0] / 20


def test_deterministic():
    integ = ShearedCellIntegrator(affine_shear, 10.0, 10.0, 16.0, shear_rate=1.0)
    pos = np.array([[1.0, 2.0, 0.0], [7.5, 8.0, 0.0]])
    runs = [integ.advance(IntegratorState(pos, 0.0, 0.0, 0, 1e-3), 2.5) for _ in range(2)]
    assert np.array_equal(runs[0].positions, runs[1].positions)
    assert runs[0].step == runs[1].step and runs[0].dt == runs[1].dt


def two_sphere_field(law):
    """Sphere 1 moves towards sphere 0 along x with speed law(gap)."""

    def velocity(positions, strain):
        gap = positions[1, 0] - positions[0, 0] - 2.0
        v = np.zeros_like(positions)
        v[1, 0] = -law(gap)
        return v

    return velocity


def test_lubrication_like_approach_never_overlaps():
    """U ~ gap (the 1/xi lubrication law): the gap decays as exp(-t) and stays positive."""
    integ = ShearedCellIntegrator(
        two_sphere_field(lambda g: g), 40.0, 40.0, 16.0, 0.0, IntegratorSettings(tolerance=1e-6, dt_max=0.1)
    )
    pos = np.array([[10.0, 10.0, 0.0], [13.0, 10.0, 0.0]])
    state = integ.advance(IntegratorState(pos, 0.0, 0.0, 0, 1e-3), 8.0)
    gap = state.positions[1, 0] - state.positions[0, 0] - 2.0
    assert gap > 0
    assert gap == pytest.approx(np.exp(-8.0), rel=1e-3)


def test_contact_floor_holds_a_constant_push():
    """A constant approach speed would overlap: the projection keeps the gap between contact_gap/2 and twice it."""
    settings = IntegratorSettings(tolerance=1e-3, dt_max=0.1, contact_gap=1e-4)
    integ = ShearedCellIntegrator(two_sphere_field(lambda g: 1.0), 40.0, 40.0, 16.0, 0.0, settings)
    pos = np.array([[10.0, 10.0, 0.0], [12.5, 10.0, 0.0]])
    state = integ.advance(IntegratorState(pos, 0.0, 0.0, 0, 1e-2), 1.0)
    gap = state.positions[1, 0] - state.positions[0, 0] - 2.0
    assert 0.5e-4 <= gap <= 2e-4 * (1 + 1e-9)
    assert integ.contacts_projected > 0
    # the spheres' centre of mass moved as the unconstrained motion would (symmetric projection)
    assert state.positions[:, 0].mean() == pytest.approx((10.0 + 12.5 - 1.0) / 2, abs=1e-9)


def test_step_that_overlaps_deeply_is_retried():
    """A huge first step would put the spheres through each other: it is rejected and shortened."""
    settings = IntegratorSettings(tolerance=1.0, dt_max=1.0, contact_gap=1e-6)
    integ = ShearedCellIntegrator(two_sphere_field(lambda g: 10.0 * max(g, 0.0) + 0.1), 40.0, 40.0, 16.0, 0.0, settings)
    pos = np.array([[10.0, 10.0, 0.0], [13.0, 10.0, 0.0]])
    state = integ.advance(IntegratorState(pos, 0.0, 0.0, 0, 1.0), 1.0)
    assert state.positions[1, 0] - state.positions[0, 0] - 2.0 >= 0.5e-6 * (1 - 1e-9)
    assert state.step > 1


def test_projection_follows_a_push_cascade_through_a_contact_network():
    """A 42-contact network from an Ma = 1e-4 run (tests/data/README.md): the pushes reach pairs beyond the
    first search, so the projection must widen its search until a fresh search finds every gap above the
    floor (it once gave up after five rounds and the run died). The result moves no sphere by more than the
    overlap it undoes plus the cascade along the network."""
    from pathlib import Path

    from ersim.geometry import pairs_within

    data = np.load(Path(__file__).parent / "data" / "contact_cascade_n25.npz")
    positions, lattice = data["positions"], data["lattice"]
    settings = IntegratorSettings(contact_gap=1e-6)
    integ = ShearedCellIntegrator(affine_shear, lattice[0, 0], lattice[1, 1], lattice[2, 2], 1.0, settings)
    before = pairs_within(positions, lattice, 2.0 + 1e-5)
    assert (before.distance[before.i != before.j] - 2.0).min() < 0.0  # the trial overlaps
    out = integ.project_contacts(positions, lattice)
    assert out is not None
    after = pairs_within(out, lattice, 2.01)
    gaps = after.distance[after.i != after.j] - 2.0
    assert gaps.min() >= 0.5e-6 * (1 - 1e-9)
    assert np.abs(out - positions).max() < 1e-4  # measured 1.7e-5
    assert np.allclose(out.mean(axis=0), positions.mean(axis=0), atol=1e-12)  # symmetric pushes


def test_fixed_euler_steps_follow_the_discrete_map():
    """fixed_step: explicit Euler, x_{n+1} = x_n - dt (x_n - c) gives c + (x_0 - c)(1 - dt)^n exactly, in
    T / dt steps; its error against exp(-t) halves with the step (first order)."""
    centre = np.array([5.0, 5.0, 0.0])
    start = np.array([[1.0, 2.0, 0.0]])
    errors = []
    for dt in (0.01, 0.005):
        integ = ShearedCellIntegrator(
            lambda p, s: -(p - centre), 10.0, 10.0, 16.0, 0.0, IntegratorSettings(fixed_step=dt)
        )
        state = integ.advance(IntegratorState(start, 0.0, 0.0, 0, dt), 0.5)
        state = integ.advance(state, 1.0)  # an output time on a step boundary: no shortened step
        n = round(1.0 / dt)
        assert state.step == n and state.dt == dt and state.time == 1.0
        np.testing.assert_allclose(state.positions, centre + (start - centre) * (1.0 - dt) ** n, rtol=0, atol=1e-12)
        errors.append(np.abs(state.positions - (centre + (start - centre) * np.exp(-1.0))).max())
    assert errors[1] / errors[0] == pytest.approx(0.5, abs=0.01)


@pytest.mark.slow  # a long fixed-step trajectory
def test_fixed_euler_steps_open_a_turning_pair_along_the_chord():
    """A pair turning rigidly (relative speed omega r, no radial velocity) separates under Euler steps:
    each step multiplies the distance by sqrt(1 + (omega dt)^2), the numerical repulsion of the docstring."""
    centre = np.array([10.0, 10.0, 0.0])
    omega, dt = 50.0, 1e-3

    def turning(positions, strain):
        r = positions - centre
        return omega * np.stack([-r[:, 1], r[:, 0], np.zeros(len(r))], axis=1)

    pos = centre + np.array([[-1.0005, 0.0, 0.0], [1.0005, 0.0, 0.0]])  # gap 1e-3
    integ = ShearedCellIntegrator(turning, 40.0, 40.0, 16.0, 0.0, IntegratorSettings(fixed_step=dt))
    state = integ.advance(IntegratorState(pos, 0.0, 0.0, 0, dt), 0.1)
    distance = np.linalg.norm(state.positions[1] - state.positions[0])
    assert distance == pytest.approx(2.001 * (1.0 + (omega * dt) ** 2) ** 50, rel=1e-12)
    assert distance - 2.0 > 0.25  # the gap grew from 1e-3 to 0.26 in a fifth of a turn
    heun = ShearedCellIntegrator(turning, 40.0, 40.0, 16.0, 0.0, IntegratorSettings(tolerance=1e-8))
    kept = heun.advance(IntegratorState(pos, 0.0, 0.0, 0, 1e-4), 0.1)
    assert np.linalg.norm(kept.positions[1] - kept.positions[0]) - 2.0 == pytest.approx(1e-3, abs=1e-5)


def test_fixed_euler_step_that_overlaps_deeply_is_split():
    """A fixed step that would drive the spheres through each other is halved until the projection can
    hold the contact floor; the step count still advances by one per fixed step."""
    integ = ShearedCellIntegrator(
        two_sphere_field(lambda g: 1.0), 40.0, 40.0, 16.0, 0.0, IntegratorSettings(fixed_step=0.5, contact_gap=1e-6)
    )
    pos = np.array([[10.0, 10.0, 0.0], [12.3, 10.0, 0.0]])
    state = integ.advance(IntegratorState(pos, 0.0, 0.0, 0, 0.5), 1.0)
    assert state.step == 2 and state.time == 1.0
    assert integ.split_steps > 0
    assert state.positions[1, 0] - state.positions[0, 0] - 2.0 >= 0.5e-6 * (1 - 1e-9)
