"""Collision models: capsules that contain the geometry, distances equal to coal's."""

from __future__ import annotations

import warnings

import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import cached_robot

import optarm
from optarm import collision
from optarm.collision import Box, Capsule, CollisionModel, Plane, Sphere

SCENE = [Sphere([0.35, 0.15, 0.4], 0.1), Capsule([0.4, -0.3, 0.2], [0.2, -0.2, 0.6], 0.05),
         Plane([0, 0, 1], -0.05)]


def _odd_capsules(robot: optarm.Robot) -> dict:
    """Random capsules for a robot without geometry (the odd test tree)."""
    rng = np.random.default_rng(4)
    names = collision.CollisionModel(robot, self_collision=False).uncovered
    return {name: (rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.1, 0.1, 3) + [0, 0, 0.2],
                   rng.uniform(0.02, 0.05)) for name in names}


def _model(name: str, **options) -> CollisionModel:
    robot = optarm.load_robot("chain9") if name == "chain9" else cached_robot(name)
    capsules = _odd_capsules(robot) if name == "odd" else None
    return CollisionModel(robot, obstacles=SCENE, capsules=capsules, **options)


def _coal_capsule(a, b, radius, placement: pin.SE3):
    """The coal capsule of segment [a, b] in a frame placed at `placement`, and its pose."""
    a, b = np.asarray(a), np.asarray(b)
    axis = b - a
    length = float(np.linalg.norm(axis))
    z = axis / length if length > 1e-12 else np.array([0.0, 0.0, 1.0])
    x = np.cross(z, [1.0, 0, 0]) if abs(z[0]) < 0.9 else np.cross(z, [0, 1.0, 0])
    x /= np.linalg.norm(x)
    R = np.c_[x, np.cross(z, x), z]
    local = pin.SE3(R, 0.5 * (a + b))
    return coal.Capsule(radius, length), placement * local   # coal takes the full length


def _coal_obstacle(o):
    if isinstance(o, Box):
        return coal.Box(*o.size), pin.SE3(o.pose[:3, :3], o.pose[:3, 3])
    if isinstance(o, Sphere):
        return coal.Sphere(o.radius), pin.SE3(np.eye(3), o.center)
    if isinstance(o, Capsule):
        return _coal_capsule(o.a, o.b, o.radius, pin.SE3.Identity())
    return coal.Halfspace(o.normal, o.offset), pin.SE3.Identity()   # solid: n·x <= offset


def _coal_distances(cm: CollisionModel, q: np.ndarray) -> np.ndarray:
    robot = cm.robot
    model = robot.pinocchio_model
    data = model.createData()
    pin.forwardKinematics(model, data, robot.pinocchio_configuration(q))
    placements = {link: [_coal_capsule(a, b, r, data.oMi[cm.joint_of(link) + 1])
                         for a, b, r in capsules] for link, capsules in cm.capsules.items()}

    def distance(first, second):
        (s1, T1), (s2, T2) = first, second
        request, result = coal.DistanceRequest(), coal.DistanceResult()
        return coal.distance(s1, coal.Transform3s(T1.rotation, T1.translation), s2,
                             coal.Transform3s(T2.rotation, T2.translation), request, result)

    out = []
    for first, second in cm.pairs:   # a pair's distance: the least over its capsules
        if isinstance(second, str):
            out.append(min(distance(placements[first][i], placements[second][j])
                           for i, j in cm.shape_pairs[(first, second)]))
        else:
            out.append(min(distance(c, _coal_obstacle(cm.obstacles[second]))
                           for c in placements[first]))
    return np.array(out)


@pytest.mark.parametrize("name, fit", [("ur5", 1), ("panda", 1), ("odd", 1), ("chain9", 1),
                                       ("ur5", 6), ("panda", 6)])
def test_distances_equal_coals(name, fit):
    """Every pair's distance is coal's (the least over its capsule pairs with fit=6)."""
    cm = _model(name, fit=fit)
    if fit > 1:
        assert max(len(c) for c in cm.capsules.values()) > 1
        assert any(len(s) > 1 for s in cm.shape_pairs.values())
    assert cm.pairs and len(cm.capsules) >= 2
    rng = np.random.default_rng(1)
    lower, upper = np.maximum(cm.robot.lower, -np.pi), np.minimum(cm.robot.upper, np.pi)
    separated = contact = 0
    worst = {True: 0.0, False: 0.0}
    for _ in range(120):
        q = rng.uniform(lower, upper)
        ours, theirs = cm.distances(q), _coal_distances(cm, q)   # (coal's signed distance)
        apart = theirs > 0
        for side in (True, False):   # separated pairs, and pairs in contact (penetration)
            chosen = apart == side
            worst[side] = max(worst[side], float(np.abs(ours[chosen] - theirs[chosen])
                                                 .max(initial=0)))
        separated += int(apart.sum())
        contact += int((theirs < -1e-3).sum())
    assert worst[True] < 1e-9 and worst[False] < 1e-9, f"{name}: {worst}"
    assert separated > 100 and contact > 10   # both cases were exercised


def _outside(points: np.ndarray, capsule) -> np.ndarray:
    """How far points (..., 3) are outside a capsule [m] (negative: inside)."""
    a, b, r = capsule
    d = b - a
    s = np.clip((points - a) @ d / max(d @ d, 1e-24), 0, 1)
    return np.linalg.norm(a + s[..., None] * d - points, axis=-1) - r


@pytest.mark.parametrize("name, fit", [("panda", 1), ("panda", 6), ("ur5", 6)])
def test_every_mesh_triangle_is_inside_one_capsule_of_its_link(name, fit):
    """Conservative: every point of every triangle inside a capsule of its link (the corners,
    the edges' midpoints and 16 random points of each), on the Panda's collision meshes and the
    UR5's visual meshes (its URDF has no collision)."""
    robot = cached_robot(name)
    cm = CollisionModel(robot, fit=fit)
    triangles, kind = collision.link_triangles(robot)
    rng = np.random.default_rng(4)
    assert kind == cm.geometry == ("collision" if name == "panda" else "visual")
    assert len(triangles) == len(cm.capsules)
    for joint, tris in triangles.items():
        link = next(name for name in cm.capsules if cm.joint_of(name) == joint)
        assert 1 <= len(cm.capsules[link]) <= fit
        weights = np.vstack([np.eye(3), [[0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]],
                             rng.dirichlet(np.ones(3), 16)])
        points = np.einsum("kv,tvx->tkx", weights, tris)
        worst = np.min([_outside(points, c) for c in cm.capsules[link]], axis=0)
        assert worst.max() <= 1e-12, (link, worst.max())
        assert len(tris) > 100   # the meshes' triangles, not a handful of points
    if fit > 1:   # and tighter: less volume than one capsule per link, on every link together
        one = CollisionModel(robot, fit=1)
        volume = {m: sum(collision.capsule_volume(c) for cs in m.capsules.values() for c in cs)
                  for m in (cm, one)}
        assert volume[cm] < 0.85 * volume[one], volume


def test_capsules_contain_cylinders_exactly_sampled():
    """The chain's links are URDF cylinders: points on the true surface lie inside."""
    cm = CollisionModel(optarm.load_robot("chain9"))
    rng = np.random.default_rng(2)
    angle, z = rng.uniform(0, 2 * np.pi, 2000), rng.uniform(0, 0.1, 2000)
    surface = np.c_[0.02 * np.cos(angle), 0.02 * np.sin(angle), z]   # radius 0.02, length 0.1
    for link, capsules in cm.capsules.items():
        if link == "base":
            continue
        assert len(capsules) == 1, link   # a cylinder is one capsule: no split makes it smaller
        assert (_outside(surface, capsules[0]) <= 1e-12).all(), link
        assert capsules[0][2] < 0.021   # and hardly bigger: the circumscribed polygon's 0.5 %


def test_with_obstacles_changes_numbers_not_code():
    cm = _model("panda")
    q = np.zeros(cm.robot.nq)
    before = cm.distances(q)
    moved = cm.with_obstacles([Sphere([0.0, 0.0, 0.7], 0.1), SCENE[1], SCENE[2]])
    assert moved.function is cm.function and moved.pairs == cm.pairs
    after = moved.distances(q)
    sphere = [i for i, (_, o) in enumerate(cm.pairs) if o == 0]
    assert np.abs(after[sphere] - before[sphere]).min() > 1e-3
    others = [i for i in range(len(cm.pairs)) if i not in sphere]
    assert np.array_equal(after[others], before[others])
    np.testing.assert_allclose(after, _coal_distances(moved, q), atol=1e-9)
    np.testing.assert_array_equal(cm.distances(q), before)   # the original is unchanged
    with pytest.raises(optarm.InputError, match="same kinds in the same order"):
        cm.with_obstacles([SCENE[2], SCENE[0], SCENE[1]])


def test_pairs_leave_out_neighbours_neutral_contacts_srdf_and_ignored(tmp_path):
    robot = cached_robot("panda")
    cm = CollisionModel(robot)
    parents = {cm.joint_of(link) for link in cm.capsules}
    assert ("panda_link1", "panda_link2") not in cm.pairs       # parent and child
    assert cm.distances(np.zeros(robot.nq)).min() > 0.01     # none touches (1 cm) at q = 0
    assert len(parents) == len(cm.capsules)
    srdf = tmp_path / "panda.srdf"
    srdf.write_text('<robot name="panda"><disable_collisions link1="panda_link0" '
                    'link2="panda_link5" reason="Never"/></robot>')
    fewer = CollisionModel(robot, srdf=srdf, ignore=[("panda_link1", "panda_link4")])
    assert set(cm.pairs) - set(fewer.pairs) == {("panda_link0", "panda_link5"),
                                                ("panda_link1", "panda_link4")}


def _random_configurations(robot, count, seed):
    rng = np.random.default_rng(seed)
    low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(low, high, (count, robot.nq))


@pytest.mark.parametrize("name", ["ur5", "panda", "baxter"])
def test_the_collision_matrix_leaves_out_what_sampling_finds_and_says_why(name):
    """MoveIt's rules by sampling, checked on configurations the model did not sample (another
    seed), with the full model (samples=0) as the reference: a "fixed" pair's distance barely
    moves, an "always" pair is nearly always touching, a "never" pair stays far, and every pair
    kept is none of these."""
    robot = cached_robot(name)
    cm, full = CollisionModel(robot), CollisionModel(robot, samples=0)
    assert set(cm.pairs) <= set(full.pairs) and set(full.pairs) - set(cm.pairs) == {
        p for p, why in cm.disabled.items() if why in ("fixed", "always", "never")}
    assert CollisionModel(robot).pairs == cm.pairs                     # seeded: the same
    Q = _random_configurations(robot, 1000, seed=99)
    d = np.array([full.distances(q) for q in Q])
    column = {p: k for k, p in enumerate(full.pairs)}
    for pair, why in cm.disabled.items():
        if why in ("adjacent", "default", "srdf", "ignored"):
            continue
        row = d[:, column[pair]]
        if why == "fixed":
            assert row.max() - row.min() < 0.01 + 2e-3, pair
        elif why == "always":
            assert np.mean(row < 0.01) > 0.9, pair
        elif why == "never":
            assert row.min() > 0.1 - 0.03, pair
    for pair in cm.pairs:
        row = d[:, column[pair]]
        assert row.max() - row.min() > 0.01 - 2e-3 and np.mean(row < 0.01) < 0.97, pair
    if name == "ur5":   # the wrist pair 8–13 mm apart everywhere; the forearm and wrist_2 at q=0
        assert cm.disabled[("wrist_1_link", "wrist_3_link")] == "fixed"
        assert cm.disabled[("forearm_link", "wrist_2_link")] == "default"
        clear = np.mean([cm.distances(q).min() > 0.01 for q in Q])
        clear_before = np.mean((d[:, [column[p] for p in full.pairs
                                      if cm.disabled.get(p) != "default"]] > 0.02).all(axis=1))
        # the README's figures: 12 pairs, 47 % clear at 1 cm with one capsule per link (75 % with
        # fit=6; coal on the meshes: 74 %; 1 000 samples: ±1.6 % one sigma, so ±6 % is four),
        # none clear at 2 cm before the matrix
        assert len(cm.pairs) == 12, cm.pairs
        assert abs(clear - 0.47) < 0.06 and clear_before < 0.01, clear
        fitted = CollisionModel(robot, fit=6)
        assert fitted.pairs == cm.pairs
        assert abs(np.mean([fitted.distances(q).min() > 0.01 for q in Q]) - 0.75) < 0.06


@pytest.mark.parametrize("bad, message", [
    ({"obstacles": ["sphere"]},
     "must be a collision.Sphere, Capsule, Plane, Box, Mesh or PointCloud"),
    ({"obstacles": 5}, "'obstacles' of collision.CollisionModel must be a list"),
    ({"samples": -1}, "'samples' option of collision.CollisionModel must be an integer"),
    ({"near": "far"}, "'near' option of collision.CollisionModel must be a float"),
    ({"ignore": "panda_link1"}, "'ignore' option of collision.CollisionModel must be a list"),
    ({"capsules": {"nowhere": ([0, 0, 0], [0, 0, 1], 0.1)}}, "'nowhere' in the capsules"),
    ({"capsules": {"panda_link3": ([0, 0, 0], 0.1)}}, r"must be \(a \(3,\), b \(3,\), radius\)"),
    ({"capsules": -1}, "'capsules' option of collision.CollisionModel must be a dict"),
    ({"srdf": 0}, "'srdf' option of collision.CollisionModel must be a path"),
    ({"ignore": [("panda_link1", 3)]}, r"Obstacle index 3 in 'ignore' is not in \[0, 0\)"),
    ({"srdf": "/nonexistent.srdf"}, "Cannot read the SRDF"),
])
def test_bad_arguments_name_what_is_wrong(bad, message):
    with pytest.raises(optarm.InputError, match=message):
        CollisionModel(cached_robot("panda"), **bad)


@pytest.mark.parametrize("make, message", [
    (lambda: Sphere([0, 0], 0.1), r"'center' argument of collision.Sphere must have shape"),
    (lambda: Sphere([0, 0, 0], -1), "'radius'"),
    (lambda: Capsule([0, 0, 0], [0, 0, np.nan], 0.1), "'b' argument of collision.Capsule"),
    (lambda: Plane([0, 0, 0]), "must not be zero"),
])
def test_bad_obstacles_are_refused(make, message):
    with pytest.raises(optarm.InputError, match=message):
        make()


# -- IK clear of collisions ---------------------------------------------------------------

OBSTACLE = Sphere([0.45, 0.0, 0.45], 0.1)
MIN_DISTANCE = 0.01


def _clear_targets(cm: CollisionModel, count: int, seed: int):
    """Poses of random configurations clear of every collision, and random guesses."""
    robot = cm.robot
    rng = np.random.default_rng(seed)
    lower, upper = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    out = []
    while len(out) < count:
        q = rng.uniform(lower, upper)
        if cm.distances(q).min() > MIN_DISTANCE:
            out.append((robot.fk(q), rng.uniform(lower, upper)))
    return out


@pytest.mark.parametrize("name, method", [("panda", "qp"), ("panda", "nlp"), ("ur5", "qp"),
                                          ("ur5", "nlp")])
def test_ik_solutions_stay_clear_of_obstacles_and_of_the_robot_itself(name, method):
    from optarm import ik

    cm = CollisionModel(cached_robot(name), obstacles=[OBSTACLE])
    assert any(isinstance(other, str) for _, other in cm.pairs)    # self pairs are checked
    targets = _clear_targets(cm, 20, seed=5)
    converged = 0
    for T, guess in targets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)   # the few misses are counted
            result = ik.solve(cm.robot, ik.Pose(T), guess, method=method, collision=cm,
                              min_distance=MIN_DISTANCE)
        if result.converged:
            converged += 1
            assert cm.distances(result.q).min() >= MIN_DISTANCE - 1e-6
            reached = cm.robot.fk(result.q)
            assert np.abs(reached[:3, 3] - T[:3, 3]).max() < 1e-4
            assert np.all(result.q >= cm.robot.lower - 1e-9)
            assert np.all(result.q <= cm.robot.upper + 1e-9)
        else:
            assert result.status in ("in_collision", "local_minimum", "max_iter",
                                     "line_search_failed")
    assert converged >= 19, f"{name} {method}: {converged}/20"


def test_a_target_inside_an_obstacle_is_not_reached_and_says_so():
    from optarm import ik

    robot = cached_robot("panda")
    q = np.array([0.0, 0.3, 0.0, -1.8, 0.0, 2.0, 0.8])
    T = robot.fk(q)
    cm = CollisionModel(robot, obstacles=[Sphere(T[:3, 3], 0.08)])   # around the hand
    for method in ("qp", "nlp"):
        with pytest.warns(optarm.ik.IKWarning, match="did not converge"):
            result = ik.solve(robot, ik.Pose(T), q, method=method, collision=cm,
                              min_distance=MIN_DISTANCE, restarts=2)
        assert not result.converged


def test_binding_clearances_hold_exactly_and_a_miss_is_reported_in_collision():
    """Guesses in collision with a ball next to the elbow, a hand target that needs the elbow
    moved: the clearance binds (a converged q sits on it) and holds; a ball next to the
    forearm that the target cannot avoid: every unconverged result says "in_collision" and is
    closer than the clearance (never converged)."""
    from optarm import ik

    robot = cached_robot("panda")
    rng = np.random.default_rng(3)
    clearances, statuses = [], {}
    for offset, frame in ((0.09, "panda_link4"), (0.12, "panda_link5")):
        for _ in range(12):
            q = np.clip(robot.mid_limits + rng.uniform(-0.8, 0.8, 7), robot.lower, robot.upper)
            hand, joint = robot.fk(q)[:3, 3], robot.fk(q, frame=frame)[:3, 3]
            away = (joint - hand) / np.linalg.norm(joint - hand)
            center = joint + offset * away if frame == "panda_link4" else joint + [offset, 0, 0]
            cm = CollisionModel(robot, self_collision=False, obstacles=[Sphere(center, 0.05)],
                                fit=1)   # (the offsets put the ball into one capsule per link)
            assert cm.distances(q).min() < 0   # the guess is in collision
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ik.IKWarning)
                result = ik.solve(robot, ik.Position(hand), q, method="qp", collision=cm,
                                  min_distance=0.02)
            d = cm.distances(result.q).min()
            statuses[result.status] = statuses.get(result.status, 0) + 1
            if result.converged:
                assert d >= 0.02 - 1e-6 and np.abs(robot.fk(result.q)[:3, 3] - hand).max() < 1e-5
                clearances.append(d)
            else:
                assert result.status == "in_collision" and d < 0.02, (result.status, d)
    assert len(clearances) >= 12 and min(clearances) < 0.02 + 1e-4   # it binds
    assert statuses.get("in_collision", 0) >= 5, statuses


def test_collision_options_are_checked():
    from optarm import ik

    panda, ur5 = cached_robot("panda"), cached_robot("ur5")
    cm = CollisionModel(panda, obstacles=[OBSTACLE])
    T = panda.fk(np.zeros(7))
    with pytest.raises(optarm.InputError, match="do not apply to method 'gauss-newton'"):
        ik.solve(panda, ik.Pose(T), np.zeros(7), collision=cm)
    with pytest.raises(optarm.InputError, match="model of 'panda', not of 'ur5'"):
        ik.solve(ur5, ik.Pose(ur5.fk(np.zeros(6))), np.zeros(6), method="qp", collision=cm)
    with pytest.raises(optarm.InputError, match="must be an optarm.collision.CollisionModel"):
        ik.solve(panda, ik.Pose(T), np.zeros(7), method="nlp", collision=[OBSTACLE])
    with pytest.raises(optarm.InputError, match="'min_distance'"):
        ik.solve(panda, ik.Pose(T), np.zeros(7), method="qp", collision=cm, min_distance=-1)



# -- trajectories clear of collisions ------------------------------------------------------


def _straight_motion(robot):
    """(q0, q1, the unobstructed minimum-jerk motion between them, its middle's position)."""
    from optarm import trajectory

    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    q1 = np.array([1.6, -1.2, 1.5, -1.9, -1.57, 0.0])
    free = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk")
    return q0, q1, free, robot.fk(free.q[len(free.q) // 2])[:3, 3]


def test_an_optimized_motion_goes_around_an_obstacle_on_its_straight_path():
    from optarm import trajectory
    from optarm.errors import SolveWarning

    robot = cached_robot("ur5")
    q0, q1, free, middle = _straight_motion(robot)
    cm = CollisionModel(robot, obstacles=[Sphere(middle, 0.08)])
    assert min(cm.distances(q).min() for q in free.q) < -0.05   # the plain motion hits it
    clear = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", collision=cm,
                                min_distance=0.005)
    assert clear.converged, clear.attempts
    dense = clear.sample(np.linspace(0.0, clear.duration, 2001))[0]   # between knots too
    assert min(cm.distances(q).min() for q in dense) >= 0.005 - 1e-6
    assert np.allclose(clear.q[0], q0) and np.allclose(clear.q[-1], q1)
    assert (np.abs(clear.qd) <= robot.velocity_limit + 1e-6).all()
    # another placement of the same obstacle: the same NLP, new numbers
    entries = len(robot.build_cache)
    moved = cm.with_obstacles([Sphere(middle + [0, 0, 0.05], 0.08)])
    again = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", collision=moved,
                                min_distance=0.005)
    assert again.converged and len(robot.build_cache) == entries
    dense = again.sample(np.linspace(0.0, again.duration, 2001))[0]
    assert min(moved.distances(q).min() for q in dense) >= 0.005 - 1e-6
    # a start inside the clearance: infeasible at once, with a warning that says why
    with pytest.warns(SolveWarning, match="closer than min_distance"):
        blocked = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", collision=cm,
                                      min_distance=0.5)
    assert blocked.status == "infeasible" and blocked.iterations == 0


def test_an_optimized_motion_goes_around_a_box_on_its_straight_path():
    """A box's stage derivatives go through the distances (Gauss–Newton in the box's
    geometry): the motion converges and keeps its clearance between the knots."""
    from optarm import trajectory

    robot = cached_robot("ur5")
    q0, q1, free, middle = _straight_motion(robot)
    pose = _box_pose(middle, [0.3, 0.2, 0.5])
    cm = CollisionModel(robot, obstacles=[Box([0.16, 0.12, 0.2], pose)])
    assert min(cm.distances(q).min() for q in free.q) < -0.05   # the plain motion hits it
    clear = trajectory.optimize(robot, q0, q1, duration=2.0, cost="jerk", collision=cm,
                                min_distance=0.005)
    assert clear.converged, clear.attempts
    dense = clear.sample(np.linspace(0.0, clear.duration, 2001))[0]   # between knots too
    assert min(cm.distances(q).min() for q in dense) >= 0.005 - 1e-6
    assert min(_coal_distances(cm, q).min() for q in dense[::20]) >= 0.005 - 1e-6
    np.testing.assert_allclose(clear.q[[0, -1]], [q0, q1], atol=1e-9)


def test_obstacle_problems_run_and_draw_the_obstacles_and_capsules():
    from pathlib import Path

    from optarm.experiments import load_problem, run_problem, scene_of

    folder = Path(__file__).parents[1] / "problems"
    for name in ("constrained_qp_ur5_around_an_obstacle", "constrained_nlp_ur5_around_an_obstacle"):
        outcome = run_problem(load_problem(folder / f"{name}.toml"))
        assert outcome.result.converged and outcome.summary["clearance"] >= 0.01 - 1e-6
        packed = b"".join(scene_of(outcome).commands)
        assert b"/obstacles/0" in packed and b"/capsules/wrist_3_link" in packed


def test_the_c_solver_clear_of_collisions_follows_the_python_loop():
    """The whole solve in C (``*_solve_clear``) and the Python reference (with daqp, an exact
    active set as the C's) reach the same statuses and solutions."""
    from optarm import ik
    from optarm.ik.problem import lower
    from optarm.ik.solvers.qp import c_solver

    robot = cached_robot("ur5")   # a third of its plain solutions are in collision
    cm = CollisionModel(robot, obstacles=[OBSTACLE])
    candidates = _clear_targets(cm, 80, seed=11)
    task = ik.Pose(candidates[0][0])
    problem = lower(robot, (task,))
    c_solver(robot, problem, wait=True, collision=cm)   # built now, not in the background
    c_solver(robot, problem, wait=True)                 # (and the plain one)
    assert c_solver(robot, problem, wait=False, collision=cm) is not None
    # the plain attempt comes first: the targets whose plain solution is in collision are the
    # ones that compare the rows loops; four of them and four others
    colliding, clear = [], []
    for T, guess in candidates:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            blind = ik.solve(robot, ik.Pose(T), guess, method="qp", restarts=0, max_iter=60)
        hit = blind.converged and cm.distances(blind.q).min() < MIN_DISTANCE - 1e-6
        (colliding if hit else clear).append((T, guess))
    assert len(colliding) >= 4
    for T, guess in colliding[:4] + clear[:4]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            in_c = ik.solve(robot, ik.Pose(T), guess, method="qp", collision=cm,
                            min_distance=MIN_DISTANCE, restarts=0, max_iter=60)
            # daqp: an exact active set, as C's (proxqp fails some of these QPs)
            in_python = ik.solve(robot, ik.Pose(T), guess, method="qp", collision=cm,
                                 min_distance=MIN_DISTANCE, restarts=0, max_iter=60,
                                 solver="daqp")
        assert in_c.status == in_python.status
        if in_c.converged:
            assert cm.distances(in_c.q).min() >= MIN_DISTANCE - 1e-6
            assert np.abs(in_c.q - in_python.q).max() < 1e-6   # the same solution
    # the obstacles are an input: moved, the same library answers for the new placement
    moved = cm.with_obstacles([Sphere([0.3, 0.3, 0.5], 0.1)])
    assert c_solver(robot, problem, wait=False, collision=moved) is c_solver(
        robot, problem, wait=False, collision=cm)
    T, guess = _clear_targets(moved, 1, seed=12)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ik.IKWarning)
        result = ik.solve(robot, ik.Pose(T), guess, method="qp", collision=moved,
                          min_distance=MIN_DISTANCE)
    assert not result.converged or moved.distances(result.q).min() >= MIN_DISTANCE - 1e-6


def test_an_exported_c_solver_takes_the_obstacles_as_an_input(tmp_path):
    import shutil
    import subprocess

    from optarm import codegen
    from optarm.rotations import matrix_from_rpy

    robot = cached_robot("ur5")
    cm = CollisionModel(robot, obstacles=[Sphere([0.45, 0.0, 0.35], 0.1)])
    generated = codegen.generate(robot, ["ik_pose"], tmp_path / "c", collision=cm)
    text = generated.header.read_text()
    assert "ur5_ik_pose_solve_clear" in text and "UR5_IK_IN_COLLISION = 6" in text
    assert "4 numbers" in generated.readme.read_text()   # the obstacles' layout documented
    cc = shutil.which("cc")
    proc = subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-c",
                           str(generated.source), "-o", str(tmp_path / "ur5.o")],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lib = codegen.compile(robot, ["ik_pose"], directory=tmp_path / "lib", collision=cm)
    T = np.eye(4)
    T[:3, :3] = matrix_from_rpy([np.pi, 0, 0])
    T[:3, 3] = [0.35, 0.35, 0.25]
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])   # inside the ball
    assert cm.distances(q0).min() < 0
    result = lib.ik_pose(T, q0, min_distance=MIN_DISTANCE)
    assert result.converged and cm.distances(result.q).min() >= MIN_DISTANCE - 1e-6
    target = Sphere(T[:3, 3], 0.05)   # a ball around the target: no clear solution
    blocked = cm.with_obstacles([target])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optarm.ik.IKWarning)
        result = lib.ik_pose(T, q0, obstacles=blocked.parameters, min_distance=MIN_DISTANCE,
                             restarts=2)
    assert not result.converged
    with pytest.raises(optarm.InputError, match="'obstacles' argument of CompiledLibrary"):
        lib.ik_pose(T, q0, obstacles=[0.0, 0.0])
    plain = codegen.compile(robot, ["ik_pose"], directory=tmp_path / "plain")
    with pytest.raises(optarm.InputError, match="generated without a collision model"):
        plain.ik_pose(T, q0, obstacles=cm.parameters)


def test_optarm_codegen_takes_a_collision_file(tmp_path):
    import subprocess
    import sys

    scene = tmp_path / "scene.toml"
    scene.write_text("[collision]\nspheres = [[0.45, 0.0, 0.35, 0.1]]\n")
    proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur5", "--functions",
                           "ik_pose", "--out", str(tmp_path / "c"), "--collision", str(scene)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "ur5_ik_pose_solve_clear" in (tmp_path / "c" / "ur5.h").read_text()
    scene.write_text("[collision]\nboxes = [[0.5, 0.3, 0.2, 0, 0, 0.3, 0.4, 0.1, 0.4]]\n")
    proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur5", "--functions",
                           "ik_pose", "--out", str(tmp_path / "b"), "--collision", str(scene)],
                          capture_output=True, text=True)   # (a box: its distance in C too)
    assert proc.returncode == 0, proc.stderr
    assert "box (centre (3), rotation (9, row by row), half sizes (3))" in (
        tmp_path / "b" / "README.md").read_text()
    from optarm.experiments.ik import collision_file

    box = collision_file(scene, cached_robot("ur5")).obstacles[0]
    assert isinstance(box, Box) and np.allclose(box.size, [0.4, 0.1, 0.4])
    assert np.allclose(box.pose[:3, 3], [0.5, 0.3, 0.2])
    for text, message in (("[collision]\ncubes = 1\n", "unknown key(s) ['cubes']"),
                          ("[solver]\nx = 1\n", "a collision file has one [collision] table"),
                          ("[collision\n", "TOML syntax error")):
        scene.write_text(text)
        proc = subprocess.run([sys.executable, "-m", "optarm", "codegen", "ur5", "--functions",
                               "ik_pose", "--out", str(tmp_path / "d"), "--collision",
                               str(scene)], capture_output=True, text=True)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and message in lines[0], proc.stderr


def test_geometry_that_does_not_load_is_said_not_silently_empty(tmp_path):
    """A mesh that does not resolve: one URDFWarning naming why, and no capsule (the pairs a
    solver would check are visibly none), not a silent "clear"."""
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        '<robot name="r"><link name="world"/><link name="a"><collision><geometry>'
        '<mesh filename="package://nowhere/missing.stl"/></geometry></collision>'
        '<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
        'izz="0.01"/></inertial></link>'
        '<joint name="j" type="revolute"><parent link="world"/><child link="a"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        '</robot>')
    robot = optarm.Robot.from_urdf(urdf)
    with pytest.warns(optarm.URDFWarning, match="r: its geometry did not load"):
        cm = CollisionModel(robot)
    assert cm.geometry == "none" and cm.uncovered == ["world", "a"] and not cm.pairs


@pytest.mark.parametrize("name", ["ur5", "panda", "baxter"])
def test_the_distance_speed_bounds_hold_at_random_states(name):
    """|ḋ_i| <= Σ_c ρ_ic |q̇_c| (what keeps a trajectory clear between its knots), checked with
    the distances' exact Jacobian at seeded random states and rates; the bound is not vacuous:
    some pairs come within a factor 3 of it (measured: UR5 0.72, Panda 0.47, Baxter 0.77, whose
    fingers' mimic joints follow their sources)."""
    from optarm.collision.speed import speed_bounds

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optarm.URDFWarning)   # (Baxter's sensor inertias)
        robot = cached_robot(name)
    cm = CollisionModel(robot, obstacles=[Sphere([0.4, 0.1, 0.3], 0.05)])
    rho = speed_bounds(cm)
    assert rho.shape == (len(cm.pairs), robot.nq) and (rho >= 0).all()
    rng = np.random.default_rng(3)
    low = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    high = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    tightest = 0.0
    for _ in range(200):
        q, qd = rng.uniform(low, high), rng.uniform(-1, 1, robot.nq)
        _, J = cm.distances_and_jacobian(q)
        rate, bound = np.abs(J @ qd), rho @ np.abs(qd)
        assert (rate <= bound + 1e-12).all()
        tightest = max(tightest, float(np.max(rate / bound)))
    assert tightest > 1 / 3


# -- boxes --------------------------------------------------------------------------------

def _box_pose(xyz, rpy) -> np.ndarray:
    from optarm.rotations import matrix_from_rpy

    T = np.eye(4)
    T[:3, :3], T[:3, 3] = matrix_from_rpy(rpy), xyz
    return T


BOXES = [Box([0.3, 0.6, 0.05], _box_pose([0.45, 0.0, 0.3], [0.2, -0.1, 0.4])),   # a shelf
         Box([0.08, 0.08, 0.7], _box_pose([0.3, -0.35, 0.35], [0.0, 0.3, 0.0]))]  # a post


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_box_distances_equal_coals_outside_and_are_negative_inside(name):
    """(Outside, the capsule-to-box distance is exact; inside it is the depth of the capsule
    segment's deepest point minus the radius, negative as coal's penetration depth is.)"""
    cm = CollisionModel(cached_robot(name), obstacles=BOXES, self_collision=False)
    rng = np.random.default_rng(3)
    lower, upper = np.maximum(cm.robot.lower, -np.pi), np.minimum(cm.robot.upper, np.pi)
    worst, apart, inside = 0.0, 0, 0
    for _ in range(150):
        q = rng.uniform(lower, upper)
        ours, theirs = cm.distances(q), _coal_distances(cm, q)
        out = theirs > 0
        worst = max(worst, float(np.abs(ours[out] - theirs[out]).max(initial=0)))
        deep = theirs < -1e-3
        assert np.all(ours[deep] < 0), (q, ours[deep], theirs[deep])
        apart, inside = apart + int(out.sum()), inside + int(deep.sum())
    assert worst < 1e-9, worst
    assert apart > 200 and inside > 10   # both exercised


def test_a_moved_box_changes_numbers_not_code_and_ik_stays_clear_of_it():
    from optarm import ik

    robot = cached_robot("ur5")
    cm = CollisionModel(robot, obstacles=BOXES)
    moved = cm.with_obstacles([BOXES[0], Box([0.08, 0.08, 0.7], _box_pose([0.3, 0.35, 0.35],
                                                                          [0, -0.3, 0]))])
    assert moved.function is cm.function   # (the obstacles' numbers are an input)
    q = np.array([0.5, -1.2, 1.4, -1.6, -1.5, 0.3])
    assert not np.allclose(moved.distances(q), cm.distances(q))
    targets = _clear_targets(cm, 12, seed=8)
    converged = 0
    for T, guess in targets:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ik.IKWarning)
            result = ik.solve(robot, ik.Pose(T), guess, method="qp", collision=cm,
                              min_distance=MIN_DISTANCE)
        if result.converged:
            converged += 1   # clear by coal's distances too
            assert _coal_distances(cm, result.q).min() >= MIN_DISTANCE - 1e-6
            assert np.abs(robot.fk(result.q) - T).max() < 1e-5
    assert converged >= 10, converged


def test_the_segment_box_distance_equals_an_independent_search():
    """Against a ternary search of the box's signed distance along the segment (convex:
    exact to rounding), on segments through the box's extended edge and corner lines (ties
    of breakpoints), through the box, and anywhere."""
    import casadi as ca
    from scipy.spatial.transform import Rotation

    from optarm.symbolic.collision import segment_box

    a, b, c, h = (ca.SX.sym(n, 3) for n in "abch")
    R = ca.SX.sym("R", 3, 3)
    f = ca.Function("f", [a, b, c, R, h], [segment_box(a, b, c, R, h)])

    def sdf(x, half):
        depth = np.abs(x) - half
        return np.linalg.norm(np.maximum(depth, 0)) + min(depth.max(), 0)

    def search(p, q, half):
        lo, hi = 0.0, 1.0
        for _ in range(200):
            m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
            if sdf(p + m1 * (q - p), half) <= sdf(p + m2 * (q - p), half):
                hi = m2
            else:
                lo = m1
        return min(sdf(p + t * (q - p), half) for t in (0.0, 1.0, (lo + hi) / 2))

    rng = np.random.default_rng(7)
    for k in range(300):
        C, Rm = rng.uniform(-0.3, 0.3, 3), Rotation.random(random_state=k).as_matrix()
        H = rng.uniform(0.05, 0.5, 3)
        if k % 3 == 0:   # through an extended edge or corner line
            corner, direction = C + Rm @ (H * rng.choice([-1, 1], 3)), rng.normal(size=3)
            A = corner if k % 2 else corner - rng.uniform(0.1, 1) * direction
            B = corner + rng.uniform(0.1, 1) * direction
        elif k % 3 == 1:   # through the box
            A, B = C - Rm @ (3 * H * rng.uniform(0.5, 1, 3)), C + Rm @ (3 * H * rng.uniform(
                0.5, 1, 3))
        else:
            A, B = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        ours = float(f(A, B, C, Rm, H))
        assert ours == pytest.approx(search(Rm.T @ (A - C), Rm.T @ (B - C), H), abs=1e-9), k
    # a segment end 4e-16 off a face plane (rounding) used to hide the piece of the minimum
    assert float(f([0.1, -1, 0.5], [0.6, -0.5, 1.0], [0.4, 0, 0], np.eye(3),
                   [0.3, 0.2, 0.2])) == pytest.approx(0.7778174593052023, abs=1e-12)
    assert float(f([-2, 0, 0], [2, 0, 0], [0, 0, 0], np.eye(3), [0.5] * 3)) == -0.5


def test_the_segment_box_derivatives_equal_finite_differences():
    """Its derivatives come from the piece's closed form, not through the search that finds
    the piece: first and second derivatives in the segment's ends against central
    differences of its values, outside the box (faces, edges, corners, an end nearest) and
    through it, at seeded random segments."""
    import casadi as ca
    from scipy.spatial.transform import Rotation

    from optarm.symbolic.collision import segment_box

    e, c, h = ca.SX.sym("e", 6), ca.SX.sym("c", 3), ca.SX.sym("h", 3)
    R = ca.SX.sym("R", 3, 3)
    value = segment_box(e[:3], e[3:], c, R, h)
    f = ca.Function("f", [e, c, R, h], [value])
    H, g = ca.hessian(value, e)
    df = ca.Function("df", [e, c, R, h], [g, H])
    rng = np.random.default_rng(11)
    checked = {"outside": 0, "inside": 0}
    for k in range(400):
        C, Rm = rng.uniform(-0.3, 0.3, 3), Rotation.random(random_state=100 + k).as_matrix()
        half = rng.uniform(0.05, 0.4, 3)
        E = np.r_[rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)]
        if k % 4 == 0:   # through the box
            E = np.r_[C - Rm @ (2 * half * rng.uniform(0.6, 1, 3)),
                      C + Rm @ (2 * half * rng.uniform(0.6, 1, 3))]
        d0 = float(f(E, C, Rm, half))
        grad, hess = (np.array(x) for x in df(E, C, Rm, half))
        step = 1e-6
        fd_grad = np.array([(float(f(E + step * u, C, Rm, half)) - float(f(E - step * u, C, Rm,
                                                                           half))) / (2 * step)
                            for u in np.eye(6)])
        values_fd = [np.array(df(E + step * u, C, Rm, half)[0]).ravel() for u in np.eye(6)]
        values_bk = [np.array(df(E - step * u, C, Rm, half)[0]).ravel() for u in np.eye(6)]
        fd_hess = np.array([(a - b) / (2 * step) for a, b in zip(values_fd, values_bk,
                                                                   strict=True)])
        np.testing.assert_allclose(grad.ravel(), fd_grad, atol=1e-6, err_msg=str(k))
        np.testing.assert_allclose(hess, fd_hess, atol=1e-3 * max(1.0, np.abs(hess).max()),
                                   err_msg=str(k))
        checked["inside" if d0 < 0 else "outside"] += 1
    assert checked["outside"] > 200 and checked["inside"] > 100, checked   # both exercised


@pytest.mark.parametrize("make, message", [
    (lambda: Box([0.1, 0.0, 0.2]), "3 positive lengths"),
    (lambda: Box([0.1, np.nan, 0.2]), "'size'"),
    (lambda: Box([0.1, 0.1, 0.1], np.diag([1.0, 1.0, -1.0, 1.0])), "rigid transform"),
    (lambda: Box([0.1, 0.1, 0.1], np.full((4, 4), np.inf)), "finite"),
    (lambda: Box([0.1, 0.1, 0.1], np.diag([1.0, 1.0, 2.0, 1.0])), "rigid transform"),
    (lambda: Box([0.1, 0.1, 0.1], np.eye(3)), r"\(4, 4\)"),
])
def test_bad_boxes_are_refused(make, message):
    with pytest.raises(optarm.InputError, match=message):
        make()


def test_a_collision_file_takes_the_fit(tmp_path):
    from optarm.errors import ProblemError
    from optarm.experiments.ik import collision_file

    robot = cached_robot("panda")
    path = tmp_path / "c.toml"
    path.write_text("[collision]\nspheres = [[0.4, 0.0, 0.4, 0.1]]\nfit = 6\n")
    model = collision_file(path, robot)
    assert max(len(c) for c in model.capsules.values()) > 1
    fitted = CollisionModel(robot, fit=6).capsules
    assert list(model.capsules) == list(fitted)
    for link, capsules in model.capsules.items():
        assert len(capsules) == len(fitted[link])
        for (a, b, r), (a2, b2, r2) in zip(capsules, fitted[link], strict=True):
            np.testing.assert_allclose(np.r_[a, b, r], np.r_[a2, b2, r2], atol=1e-12)
    path.write_text("[collision]\nspheres = [[0.4, 0.0, 0.4, 0.1]]\nfit = 0\n")
    with pytest.raises(ProblemError, match="fit.*must be an integer in \\[1, 64\\]"):
        collision_file(path, robot)


def test_given_capsules_are_one_or_a_list_per_link():
    robot = cached_robot("panda")
    one = ([0.0, 0.0, -0.1], [0.0, 0.0, 0.1], 0.06)
    three = [one, ([0.0, 0.0, 0.0], [0.1, 0.0, 0.0], 0.05), ([0, 0, 0], [0, 0, 0], 0.08)]
    cm = CollisionModel(robot, capsules={"panda_link3": one, "panda_link4": three}, samples=0)
    assert len(cm.capsules["panda_link3"]) == 1 and len(cm.capsules["panda_link4"]) == 3
    np.testing.assert_array_equal(cm.capsules["panda_link4"][2][0], np.zeros(3))
    for bad in ([], [(1, 2)], "capsule"):
        with pytest.raises(optarm.InputError, match="capsule of 'panda_link4'"):
            CollisionModel(robot, capsules={"panda_link4": bad}, samples=0)
