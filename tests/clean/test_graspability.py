"""Fast Graspability on synthetic height maps whose best grasp is known analytically."""

from __future__ import annotations

import math

import numpy as np
import pytest

from upp.clean.graspability import (
    GraspabilityConfig,
    GraspEvaluator,
    JawGeometry,
    TopGrid,
    block_height_map,
    candidates_for_target,
    jaw_kernels,
)
from upp.sim.geometry import polygon_separation, rect_corners

GRID = TopGrid.covering((0.10, 0.50), (-0.25, 0.25), 0.0025)
BLOCK = (0.12, 0.03, 0.03)
HALF_STEP = math.pi / GraspabilityConfig().n_angles / 2


@pytest.fixture(scope="module")
def evaluator() -> GraspEvaluator:
    return GraspEvaluator(GRID)


def _angle_err(a: float, b: float) -> float:
    d = (a - b) % math.pi
    return min(d, math.pi - d)


def test_kernels_are_normalised_fractions_and_the_fingers_lie_outside_the_contact_region() -> None:
    jaw = JawGeometry()
    contact, fingers = jaw_kernels(0.08, 0.3, jaw, 0.0025)
    assert contact.sum() == pytest.approx(1.0, rel=1e-5) and fingers.sum() == pytest.approx(1.0, rel=1e-5)
    assert contact.min() >= 0 and fingers.min() >= 0
    # Areas: contact 80 x 22 mm, fingers 2 x 12 x 22 mm (the masks are anti-aliased, so compare sums).
    c_raw, f_raw = jaw_kernels(0.08, 0.0, jaw, 0.0025)
    assert np.count_nonzero(c_raw > 0.5 * c_raw.max()) * 0.0025**2 == pytest.approx(0.08 * 0.022, rel=0.15)
    assert not np.any(
        (c_raw > 0.5 * c_raw.max()) & (f_raw > 0.5 * f_raw.max())
    )  # shared cells are edges only


@pytest.mark.parametrize("theta", [0.0, 0.3, 1.2, -0.7])
def test_a_single_block_is_grasped_at_its_centre_across_its_short_side(evaluator, theta: float) -> None:
    height, labels = block_height_map(GRID, [(0.30, 0.02, theta, *BLOCK)])
    best = evaluator.evaluate(height, labels)[0]
    assert math.hypot(best.x_m - 0.30, best.y_m - 0.02) < 0.006
    # Across the short side: the opening axis is perpendicular to the block, within one angle step.
    assert _angle_err(best.angle_rad, theta + math.pi / 2) <= HALF_STEP + 1e-9
    assert best.labels == (0,)


def test_the_plain_score_ignores_labels_and_a_flat_table_has_no_candidate(evaluator) -> None:
    flat = np.zeros(GRID.shape, np.float32)
    assert evaluator.evaluate(flat) == []
    height, _ = block_height_map(GRID, [(0.30, 0.0, 0.0, *BLOCK)])
    best = evaluator.evaluate(height)[0]
    assert best.labels == () and math.hypot(best.x_m - 0.30, best.y_m) < 0.006


def test_two_aligned_blocks_rank_a_two_object_grasp_first_between_them(evaluator) -> None:
    height, labels = block_height_map(GRID, [(0.30, -0.02, 0.1, *BLOCK), (0.30, 0.02, 0.1, *BLOCK)])
    best = evaluator.evaluate(height, labels)[0]
    assert best.labels == (0, 1)
    assert math.hypot(best.x_m - 0.30, best.y_m) < 0.008
    assert _angle_err(best.angle_rad, 0.1 + math.pi / 2) <= HALF_STEP + 1e-9
    assert best.opening_m >= 0.07 + GraspabilityConfig().clearance_m  # both 30 mm blocks and the gap fit


@pytest.mark.parametrize("theta", [0.3, 1.2])
def test_a_staggered_pair_is_grasped_at_its_middle_not_near_an_end(theta: float) -> None:
    # Side by side (gap 1.5 cm), one block 4 cm further along its length than the other: the blurred
    # score is flat over most of the pair, its maxima lie anywhere (the plain ranking took grasps
    # 4-6 cm from the middle, where physics turns a block out of the jaw); centred, the grasp is at
    # the midpoint of the two centres, each block held 2 cm from its own centre.
    ax, perp = np.array([math.cos(theta), math.sin(theta)]), np.array([-math.sin(theta), math.cos(theta)])
    a = np.array([0.30, 0.0])
    b = a + 0.045 * perp + 0.04 * ax
    height, labels = block_height_map(GRID, [(*a, theta, *BLOCK), (*b, theta, *BLOCK)])
    best = candidates_for_target(GraspEvaluator(GRID).evaluate(height, labels), 0)[0]
    assert best.labels == (0, 1)
    assert np.linalg.norm(np.array([best.x_m, best.y_m]) - (a + b) / 2) < 2.5 * GRID.res_m
    assert _angle_err(best.angle_rad, theta + math.pi / 2) <= 3 * HALF_STEP + 1e-9
    plain = GraspEvaluator(GRID, config=GraspabilityConfig(centre_on_objects=False)).evaluate(height, labels)
    assert plain[0].labels == (0, 1)  # the same objects, wherever its maximum fell


def test_crossed_or_distant_blocks_give_no_multi_object_grasp(evaluator) -> None:
    crossed = [(0.30, 0.0, 0.0, *BLOCK), (0.30, 0.09, math.pi / 2, *BLOCK)]
    distant = [
        (0.30, -0.06, 0.0, *BLOCK),
        (0.30, 0.06, 0.0, *BLOCK),
    ]  # 90 mm of blocks and gap + fingers: too wide
    for boxes in (crossed, distant):
        height, labels = block_height_map(GRID, boxes)
        cands = evaluator.evaluate(height, labels)
        assert cands and all(c.n_objects == 1 for c in cands)
        assert {c.labels[0] for c in cands} == {0, 1}


def test_three_aligned_blocks_fit_the_stroke_together(evaluator) -> None:
    boxes = [(0.30, y, 0.0, *BLOCK) for y in (-0.031, 0.0, 0.031)]
    height, labels = block_height_map(GRID, boxes)
    assert evaluator.evaluate(height, labels)[0].labels == (0, 1, 2)


def test_grasp_target_keeps_the_candidates_that_contain_it(evaluator) -> None:
    boxes = [(0.30, -0.02, 0.0, *BLOCK), (0.30, 0.02, 0.0, *BLOCK), (0.22, -0.15, 1.0, *BLOCK)]
    height, labels = block_height_map(GRID, boxes)
    cands = evaluator.evaluate(height, labels)
    for target in range(3):
        kept = candidates_for_target(cands, target)
        assert kept and all(target in c.labels for c in kept)
    assert candidates_for_target(cands, 1)[0].labels == (0, 1)  # the pair first
    assert candidates_for_target(cands, 2)[0].labels == (2,)
    assert candidates_for_target(cands, 7) == []


def test_a_neighbour_under_a_finger_moves_the_grasp_off_it(evaluator) -> None:
    # A block 45 mm beside the target leaves room for a finger only on the far side of a narrow opening.
    height, labels = block_height_map(GRID, [(0.30, 0.0, 0.0, *BLOCK), (0.30, 0.075, 0.0, 0.12, 0.03, 0.09)])
    jaw = JawGeometry()
    neighbour = rect_corners(0.30, 0.075, 0.0, 0.12, 0.03)
    cands = candidates_for_target(evaluator.evaluate(height, labels), 0)
    assert cands
    for c in cands:
        assert c.labels == (0,)
        axis = np.array([math.cos(c.angle_rad), math.sin(c.angle_rad)])
        for side in (-1, 1):
            centre = np.array([c.x_m, c.y_m]) + side * (c.opening_m / 2 + jaw.finger_thickness_m / 2) * axis
            finger = rect_corners(*centre, c.angle_rad, jaw.finger_thickness_m, jaw.finger_width_m)
            assert polygon_separation(finger, neighbour) > -2 * GRID.res_m


def test_bad_inputs_are_refused_with_the_value() -> None:
    with pytest.raises(ValueError, match="exceed the jaw's stroke"):
        GraspEvaluator(GRID, config=GraspabilityConfig(openings_m=(0.05, 0.12)))
    ev = GraspEvaluator(GRID, config=GraspabilityConfig(n_angles=4, openings_m=(0.05,)))
    with pytest.raises(ValueError, match="grid's shape"):
        ev.evaluate(np.zeros((3, 3), np.float32))
    bad = np.zeros(GRID.shape, np.float32)
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        ev.evaluate(bad)
