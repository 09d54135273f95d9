"""Trajectory.stack_joints (vectorised through solvers.trajectory.stack_pieces).

Oracle: each part evaluated on its own (outside its span a part holds its end points), side
by side; and the union of the parts' breaks.
"""

import numpy as np
import pytest

from solvers.trajectory import Trajectory, from_hermite


def parts():
    a = from_hermite(np.array([0.0, 1.0, 3.0]), np.array([[0.0, 1.0], [1.0, -1.0], [-1.0, 2.0]]),
                     np.array([[0.0, 0.0], [0.3, -0.2], [0.0, 0.0]]))  # two joints, to 3 s
    b = Trajectory(np.array([0.0, 0.25, 0.5]), np.array([[[2.0], [1.0]], [[2.25], [0.5]]]),
                   np.array([[[0.1], [0.0], [4.0]], [[0.0], [0.2], [6.0]]]))  # harmonic, to 0.5 s
    c = from_hermite(np.array([0.0, 0.4, 1.0]), np.array([[0.5], [0.0], [1.5]]),
                     np.array([[0.0], [-1.0], [0.0]])).shifted(1.2)  # from 1.2 s to 2.2 s
    return [a, b, c]


def test_stacked_joints_equal_each_part_evaluated_alone():
    ps = parts()
    s = Trajectory.stack_joints(ps)
    assert s.dof == 4 and s.duration == 3.0
    t = np.concatenate([np.linspace(0.0, 3.0, 1201), [0.25, 0.5, 1.2, 1.6, 2.2]])
    ends = np.isin(t, [0.5, 2.2])  # where a part ends, its derivatives are one-sided
    for d in range(4):
        ref = np.concatenate([p.evaluate(t, d) for p in ps], axis=1)
        keep = ~ends if d else np.ones_like(ends)
        np.testing.assert_allclose(s.evaluate(t[keep], d), ref[keep], rtol=0, atol=1e-9)
        for end, j, p in ((0.5, 2, ps[1]), (2.2, 3, ps[2])):
            held = p.evaluate(end)[0] if d == 0 else 0.0  # after its end a part holds
            assert s.one_sided(end, d, "left")[j] == pytest.approx(p.evaluate(end, d)[0],
                                                                   abs=1e-9)
            assert s.one_sided(end, d, "right")[j] == pytest.approx(held, abs=1e-9)


def test_stacked_breaks_are_the_union_of_the_parts_breaks():
    ps = parts()
    s = Trajectory.stack_joints(ps)
    union = np.unique(np.concatenate([p.breaks for p in ps]))
    np.testing.assert_allclose(s.breaks, union, atol=1e-15)


def test_reexpanded_on_finer_breaks_the_trajectory_is_unchanged_and_holds_after_its_end():
    for part in parts()[:2]:  # polynomial (2 joints) and harmonic
        end = float(part.breaks[-1])
        fine = np.unique(np.concatenate([part.breaks, np.linspace(0.0, end + 1.0, 23)]))
        poly, harm = part.reexpand(fine, 6)
        again = Trajectory(fine, poly, harm)
        t = np.linspace(0.0, end + 1.0, 777)
        for d in range(4):
            inside = t < end
            np.testing.assert_allclose(again.evaluate(t[inside], d), part.evaluate(t[inside], d),
                                       rtol=0, atol=1e-9)
        np.testing.assert_allclose(again.evaluate(t[t > end]), np.broadcast_to(
            part.evaluate(end), (int(np.sum(t > end)), part.dof)), atol=1e-12)
        np.testing.assert_allclose(again.evaluate(t[t > end], 1), 0.0, atol=1e-12)
