"""planner_core.iris: regions grown by grow_region and the overlap graph of region_graph.

Every region is checked independently of the code under test: obstacle-freeness by an exact LP
(the Chebyshev ball of region ∩ obstacle has radius <= 1e-7, i.e. no interior overlap; scipy
linprog, written here), the ellipsoid by its support function, its volume against CVXPY + Clarabel.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from planner_core.errors import PlannerError, SpecError
from planner_core.geometry import Polytope
from planner_core.iris import IrisOptions, Region, grow_region, region_graph
from planner_core.scene import Obstacle, Scene, Start, load_scene

#: An overlap deeper than this (m) counts as interior overlap of two polytopes.
OVERLAP_TOL = 1e-7
#: Containment tolerance (m) of seed, ellipsoid and region tests.
CONTAINS_TOL = 1e-9
#: Relative volume error of the final ellipsoid against the conic reference (the issue's bar).
VOLUME_RTOL = 1e-4

SEEDS = {
    "before_door": (-0.3, 0.0, 0.8),
    "in_doorway": (0.355, 0.0, 1.0),
    "after_door": (0.8, 0.0, 0.8),
    "above_sill": (0.355, 0.0, 0.5),
    "at_sill_face_low": (0.25, 0.0, 0.05),
    "by_the_header": (0.5, 0.6, 2.0),
}


# ------------------------------------------------------------------------------ independent checks


def chebyshev_radius(A: np.ndarray, b: np.ndarray) -> float:
    """Radius of the largest ball in A x <= b (negative: empty), capped at 10 m. Own LP, HiGHS."""
    A, b = np.asarray(A, dtype=float), np.asarray(b, dtype=float)
    norms = np.linalg.norm(A, axis=1)
    result = linprog(
        np.r_[np.zeros(A.shape[1]), -1.0],
        A_ub=np.hstack([A, norms[:, None]]),
        b_ub=b,
        bounds=[(None, None)] * A.shape[1] + [(None, 10.0)],
        method="highs",
    )
    assert result.status == 0, result.message
    return float(result.x[-1])


def overlap_depth(first, second) -> float:
    return chebyshev_radius(np.vstack([first.A, second.A]), np.concatenate([first.b, second.b]))


def mvie_reference_volume(A: np.ndarray, b: np.ndarray) -> float:
    C = cp.Variable((3, 3), PSD=True)
    d = cp.Variable(3)
    constraints = [cp.norm(C @ A[i]) + A[i] @ d <= b[i] for i in range(len(b))]
    problem = cp.Problem(cp.Maximize(cp.log_det(C)), constraints)
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9, max_iter=500)
    assert problem.status == cp.OPTIMAL, problem.status
    return float(4.0 / 3.0 * np.pi * np.linalg.det(C.value))


def assert_valid_region(region: Region, scene: Scene, seed, clearance: float = 0.0) -> None:
    """Seed inside, region inside the domain, ellipsoid inside the region, no obstacle overlap."""
    seed = np.asarray(seed, dtype=float)
    A, b = np.asarray(region.A), np.asarray(region.b)
    assert np.array_equal(region.seed, seed)
    assert np.max(A @ seed - b) <= CONTAINS_TOL, "the region does not contain its seed"
    vertices = np.asarray(region.vertices)
    assert len(vertices) >= 4 and region.volume > 0
    assert np.all(scene.domain.violation(vertices) <= CONTAINS_TOL), "the region leaves the domain"
    C, d = np.asarray(region.C), np.asarray(region.d)
    assert np.allclose(C, C.T, atol=0) and np.linalg.eigvalsh(C).min() > 0
    support = np.linalg.norm(A @ C, axis=1) + A @ d
    assert np.max(support - b) <= CONTAINS_TOL, "the ellipsoid leaves the region"
    for o in scene.obstacles:
        grown = o.polytope.inflated(clearance) if clearance > 0 else o.polytope
        depth = overlap_depth(region, grown)
        assert depth <= OVERLAP_TOL, f"region overlaps obstacle {o.name!r} (inflated by {clearance}) by {depth} m"


# -------------------------------------------------------------------------------- knee knocker


@pytest.fixture(scope="module")
def knee_knocker() -> Scene:
    return load_scene("knee_knocker")


@pytest.fixture(scope="module")
def regions(knee_knocker) -> dict[str, Region]:
    return {name: grow_region(knee_knocker, seed) for name, seed in SEEDS.items()}


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_knee_knocker_region_is_valid_and_obstacle_free(knee_knocker, regions, name):
    region = regions[name]
    assert_valid_region(region, knee_knocker, SEEDS[name])
    assert 1 <= region.iterations <= IrisOptions().iterations
    assert region.clearance == 0.0
    # the region is the final alternation's polytope: domain rows plus at most one plane per obstacle
    assert len(region.b) <= 6 + len(knee_knocker.obstacles)


@pytest.mark.parametrize(
    "name, free_box_volume",
    [
        ("before_door", 1.9 * 1.6 * 2.1),          # x -1.6..0.30 in front of the sill
        ("after_door", 1.19 * 1.6 * 2.1),          # x 0.41..1.6 behind it
        ("in_doorway", 3.2 * 0.764 * 1.45),        # the opening's tube, sill top to header
    ],
)
def test_knee_knocker_regions_fill_most_of_the_obvious_free_space(regions, name, free_box_volume):
    # not a bound IRIS guarantees, but a large margin under what it reaches on this simple scene
    assert regions[name].volume >= 0.5 * free_box_volume
    assert regions[name].ellipsoid.volume >= 0.1 * free_box_volume


@pytest.mark.parametrize("name", ["before_door", "in_doorway", "after_door", "above_sill"])
def test_final_ellipsoid_is_the_maximum_volume_ellipsoid_of_the_region(regions, name):
    region = regions[name]
    reference = mvie_reference_volume(np.asarray(region.A), np.asarray(region.b))
    assert abs(region.ellipsoid.volume / reference - 1.0) <= VOLUME_RTOL


@pytest.mark.parametrize("name", ["before_door", "in_doorway", "after_door", "above_sill"])
def test_clearance_keeps_the_region_off_the_inflated_obstacles(knee_knocker, regions, name):
    clearance = 0.05
    region = grow_region(knee_knocker, SEEDS[name], IrisOptions(clearance=clearance))
    assert region.clearance == clearance
    assert_valid_region(region, knee_knocker, SEEDS[name], clearance=clearance)
    # the clearance is really spent: smaller than without it, and the plain region does touch an obstacle
    assert region.volume < regions[name].volume
    assert max(overlap_depth(regions[name], o.polytope.inflated(clearance)) for o in knee_knocker.obstacles) > 0.01


def test_doorway_region_with_clearance_is_narrower_by_twice_the_clearance(knee_knocker):
    clearance = 0.05
    region = grow_region(knee_knocker, SEEDS["in_doorway"], IrisOptions(clearance=clearance))
    # at the door plane x = 0.35 the region is inside the opening shrunk by the clearance
    section = Polytope(np.vstack([region.A, [[1.0, 0, 0], [-1.0, 0, 0]]]), np.r_[region.b, 0.35, -0.35 + 1e-6])
    lo, hi = section.vertices.min(axis=0), section.vertices.max(axis=0)
    assert lo[1] >= -0.382 + clearance - 1e-7 and hi[1] <= 0.382 - clearance + 1e-7
    assert lo[2] >= 0.40 + clearance - 1e-7 and hi[2] <= 1.85 - clearance + 1e-7


def test_seed_inside_an_obstacle_is_a_spec_error_naming_seed_and_obstacle(knee_knocker):
    with pytest.raises(SpecError, match=r"inside obstacle 'sill'") as info:
        grow_region(knee_knocker, (0.355, 0.0, 0.2))
    assert info.value.field == "seed"
    assert "[0.355, 0.0, 0.2]" in str(info.value)
    with pytest.raises(SpecError, match=r"inside obstacle 'left_jamb'"):
        grow_region(knee_knocker, (0.35, 0.6, 1.0))


def test_seed_inside_an_inflated_obstacle_is_a_spec_error(knee_knocker):
    seed = (0.355, 0.0, 0.43)  # 3 cm above the sill top: free, but not with 5 cm clearance
    assert_valid_region(grow_region(knee_knocker, seed), knee_knocker, seed)
    with pytest.raises(SpecError, match=r"inside obstacle 'sill' \(inflated by 0.050 m\)") as info:
        grow_region(knee_knocker, seed, IrisOptions(clearance=0.05))
    assert info.value.field == "seed"


@pytest.mark.parametrize("seed", [(2.0, 0.0, 1.0), (0.0, 0.0, -0.1), (0.0, 0.9, 1.0), (-1.7, 0.0, 2.2)])
def test_seed_outside_the_domain_is_a_spec_error(knee_knocker, seed):
    with pytest.raises(SpecError, match="outside the domain") as info:
        grow_region(knee_knocker, seed)
    assert info.value.field == "seed"
    assert str(list(map(float, seed))) in str(info.value)


@pytest.mark.parametrize("seed", [(-1.0, 0.0, 0.0), (1.0, 0.3, 2.1), (1.6, 0.0, 1.0)])
def test_seed_on_the_domain_boundary_gives_a_region_or_a_spec_error(knee_knocker, seed):
    # the domain is closed and check_seed accepts these (a foot target on the ground is z = 0);
    # grow_region must then grow a region around it or reject it as a SpecError, never crash
    try:
        region = grow_region(knee_knocker, seed)
    except SpecError:
        return
    assert_valid_region(region, knee_knocker, seed)


def test_seed_touching_an_obstacle_face_is_a_spec_error(knee_knocker):
    with pytest.raises(SpecError, match="'sill'") as info:
        grow_region(knee_knocker, (0.355, 0.0, 0.4))   # on the sill top
    assert info.value.field == "seed"


def test_one_iteration_cap_still_gives_a_valid_region(knee_knocker, regions):
    region = grow_region(knee_knocker, SEEDS["in_doorway"], IrisOptions(iterations=1))
    assert region.iterations == 1
    assert_valid_region(region, knee_knocker, SEEDS["in_doorway"])
    assert region.ellipsoid.volume <= regions["in_doorway"].ellipsoid.volume * (1 + VOLUME_RTOL)


@pytest.mark.parametrize(
    "options",
    [dict(iterations=0), dict(clearance=-0.05), dict(initial_radius=0.0), dict(initial_radius=-1e-3)],
    ids=["zero_iterations", "negative_clearance", "zero_initial_radius", "negative_initial_radius"],
)
def test_invalid_iris_options_are_rejected(knee_knocker, options):
    # options are user input (loadable from TOML): a bad value must be named, not crash deep inside
    # or be silently replaced (a negative clearance would otherwise be reported on the Region as-is)
    with pytest.raises((SpecError, ValueError)) as info:
        grow_region(knee_knocker, SEEDS["in_doorway"], IrisOptions(**options))
    assert not isinstance(info.value, np.linalg.LinAlgError), f"crashed instead: {info.value!r}"


def test_grow_region_is_deterministic(knee_knocker, regions):
    again = grow_region(knee_knocker, SEEDS["after_door"])
    assert np.array_equal(again.A, regions["after_door"].A) and np.array_equal(again.b, regions["after_door"].b)
    assert np.array_equal(again.C, regions["after_door"].C)


def test_region_arrays_are_read_only(regions):
    region = regions["before_door"]
    for array in (region.A, region.b, region.C, region.d, region.seed):
        with pytest.raises(ValueError):
            array[0] = 1.0


# -------------------------------------------------------------------------------- region graph


def test_region_graph_depths_are_exact_chebyshev_radii_of_the_intersections(regions):
    names = ["before_door", "in_doorway", "after_door"]
    grown = [regions[n] for n in names]
    graph = region_graph(grown)
    assert graph.size == 3 and graph.min_depth == 0.0
    depths = {(i, j): overlap_depth(grown[i], grown[j]) for i in range(3) for j in range(i + 1, 3)}
    # the doorway region overlaps the regions on both sides of the door, with real depth
    assert depths[(0, 1)] > 0.1 and depths[(1, 2)] > 0.1
    for (i, j), depth in depths.items():
        if depth > 0:
            assert graph.overlap(i, j) == pytest.approx(depth, abs=1e-7)
            assert graph.overlap(j, i) == graph.overlap(i, j)
        else:
            assert graph.overlap(i, j) == -np.inf
    assert graph.neighbours(1) == [0, 2]


def test_region_graph_min_depth_leaves_the_door_crossing_to_the_doorway_region(regions):
    grown = [regions["before_door"], regions["in_doorway"], regions["after_door"]]
    through_door = min(overlap_depth(grown[0], grown[1]), overlap_depth(grown[1], grown[2]))
    across = overlap_depth(grown[0], grown[2])
    # the two side regions meet only in a shallow sliver of the doorway, if at all
    assert across < through_door
    graph = region_graph(grown, min_depth=(max(across, 0.0) + through_door) / 2)
    assert graph.overlap(0, 2) == -np.inf
    assert graph.neighbours(0) == [1] and graph.neighbours(2) == [1] and graph.neighbours(1) == [0, 2]


def test_regions_on_opposite_sides_of_a_closed_door_do_not_overlap(knee_knocker):
    door = Obstacle("door", "box", Polytope.box([0.325, -0.382, 0.4], [0.375, 0.382, 1.85]))
    closed = Scene(
        name="closed", description="knee knocker with the door shut", path=None, domain=knee_knocker.domain,
        obstacles=knee_knocker.obstacles + (door,), surfaces=knee_knocker.surfaces, start=knee_knocker.start, seeds=(),
    )
    before = grow_region(closed, SEEDS["before_door"])
    after = grow_region(closed, SEEDS["after_door"])
    for region, seed in ((before, SEEDS["before_door"]), (after, SEEDS["after_door"])):
        assert_valid_region(region, closed, seed)
    assert overlap_depth(before, after) <= OVERLAP_TOL
    assert before.vertices[:, 0].max() <= 0.325 + 1e-7 and after.vertices[:, 0].min() >= 0.375 - 1e-7
    graph = region_graph([before, after])
    assert graph.depth == {} and graph.neighbours(0) == [] and graph.overlap(0, 1) == -np.inf


def box_region(lower, upper) -> Region:
    box = Polytope.box(lower, upper)
    centre = (np.asarray(lower, float) + np.asarray(upper, float)) / 2
    return Region(A=box.A, b=box.b, C=np.diag((np.subtract(upper, lower)) / 2), d=centre, seed=centre, iterations=1)


def test_region_graph_on_boxes_with_known_overlaps():
    regions = [
        box_region([0, 0, 0], [1, 1, 1]),
        box_region([1, 0, 0], [2, 1, 1]),            # shares the face x = 1 with 0: no interior overlap
        box_region([0.8, 0.2, 0.3], [1.5, 2, 2]),    # overlaps 0 in 0.2 x 0.8 x 0.7, 1 in 0.5 x 0.8 x 0.7
        box_region([5, 5, 5], [6, 6, 6]),            # far from everything
    ]
    graph = region_graph(regions)
    assert set(graph.depth) == {(0, 2), (1, 2)}
    assert graph.overlap(0, 2) == pytest.approx(0.1, abs=1e-9)
    assert graph.overlap(2, 1) == pytest.approx(0.25, abs=1e-9)
    assert graph.overlap(0, 1) == -np.inf and graph.overlap(3, 0) == -np.inf
    assert graph.neighbours(2) == [0, 1] and graph.neighbours(3) == []
    assert set(region_graph(regions, min_depth=0.15).depth) == {(1, 2)}


# ----------------------------------------------------------------------------- property tests

DOMAIN_LOWER = np.array([0.0, 0.0, 0.0])
DOMAIN_UPPER = np.array([2.0, 1.5, 1.0])

coordinate = st.floats(min_value=-0.2, max_value=2.2, allow_nan=False)
extent = st.floats(min_value=0.02, max_value=0.8, allow_nan=False)
boxes = st.lists(st.tuples(st.tuples(coordinate, coordinate, coordinate), st.tuples(extent, extent, extent)), min_size=1, max_size=8)
unit = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)


def box_distance(point: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    return float(np.linalg.norm(np.maximum(np.maximum(lower - point, point - upper), 0.0)))


def box_scene(boxes) -> Scene:
    """A scene of axis boxes given as (centre in domain halves, size) pairs."""
    obstacles = []
    for i, (centre, size) in enumerate(boxes):
        lower = np.array(centre) * (DOMAIN_UPPER / 2.0) - np.array(size) / 2
        obstacles.append(Obstacle(f"box{i}", "box", Polytope.box(lower, lower + np.array(size))))
    return Scene(
        name="random_boxes", description="", path=None, domain=Polytope.box(DOMAIN_LOWER, DOMAIN_UPPER),
        obstacles=tuple(obstacles), surfaces=(), start=Start(xy=np.zeros(2), yaw=0.0), seeds=(),
    )


@settings(max_examples=25, deadline=None)
@given(boxes=boxes, seed_fraction=st.tuples(unit, unit, unit))
def test_random_box_scenes_give_valid_obstacle_free_regions(boxes, seed_fraction):
    scene = box_scene(boxes)
    obstacles = scene.obstacles
    seed = DOMAIN_LOWER + np.array(seed_fraction) * (DOMAIN_UPPER - DOMAIN_LOWER)
    # free seeds only, at least 1 mm from every box and from the domain boundary
    assume(min(box_distance(seed, o.vertices.min(axis=0), o.vertices.max(axis=0)) for o in obstacles) >= 1e-3)
    assume(np.min(np.minimum(seed - DOMAIN_LOWER, DOMAIN_UPPER - seed)) >= 1e-3)
    region = grow_region(scene, seed)
    assert_valid_region(region, scene, seed)


@settings(max_examples=10, deadline=None)
@given(boxes=boxes, seed_fraction=st.tuples(unit, unit, unit))
# found by this test before IRIS kept its seed: the ellipsoid drifted and the region lost the seed
@example(boxes=[((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))] * 3 + [((2.0, 0.0, 0.0), (0.125, 1.0, 1.0))], seed_fraction=(0.9375, 0.25, 0.5))
def test_random_box_scenes_with_clearance_keep_the_clearance(boxes, seed_fraction):
    clearance = 0.03
    scene = box_scene(boxes)
    obstacles = scene.obstacles
    seed = DOMAIN_LOWER + np.array(seed_fraction) * (DOMAIN_UPPER - DOMAIN_LOWER)
    # the seed must clear the inflated boxes (face offsets, so the corner regions count as well)
    assume(all(np.max(o.A @ seed - o.b) >= clearance + 1e-3 for o in obstacles))
    assume(np.min(np.minimum(seed - DOMAIN_LOWER, DOMAIN_UPPER - seed)) >= 1e-3)
    region = grow_region(scene, seed, IrisOptions(clearance=clearance))
    assert_valid_region(region, scene, seed, clearance=clearance)


def test_errors_raised_by_grow_region_are_planner_errors(knee_knocker):
    # the one exception tree: callers catch PlannerError
    with pytest.raises(PlannerError):
        grow_region(knee_knocker, (0.355, 0.0, 0.2))
