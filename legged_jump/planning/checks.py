"""Guards around a planner solve: what is refused before IPOPT runs, and what a plan must satisfy after.

* ``ReachLimits`` / ``check_reachable``: an upper bound on how far and how high the robot can move its CoM in one jump,
  derived from the robot's geometry and joint speed limit (MJCF) and the configured flight-time bounds. A target
  beyond it is refused in milliseconds instead of IPOPT running to its CPU-time limit (``--distance 100`` took over a
  minute to fail). The bound is deliberately loose (every step is an inequality, nothing is fitted), so no target the
  NLP could solve is refused; targets between the real limit and this bound still go to IPOPT and come back as
  ``Target_Out_Of_Reach``.
* ``ground_violation`` / ``check_ground``: no collision geom of the robot below the terrain at any sample of a plan.
  The NLP bounds the CoM height, not every body's: with the bound at 0 it crouched the trunk below the ground for a
  1 m drop (``--height -1``: trunk origin at z = -0.015 m during the push, rear feet 0.38 m into the start ground in
  flight), and the 1.0 m forward jump crouched the trunk origin to z = 0.083 m with the knees 0.11 m below the
  ground (measured 2026-12-15, 100 knots; since then ``PlannerCfg.min_com_height`` = 0.15 m keeps that one out).
  Such plans are refused. The plan is checked with MuJoCo's own forward kinematics and geom sizes, independently of
  the planner's kinematics.

Ctrl-C and SIGTERM during a solve: ``interrupt.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .config import InfeasibleJumpError, JumpTarget, PlannerCfg
from .robot import RobotModel

GRAVITY = 9.81
#: How far (m) a geom may reach below the terrain before a plan is refused: the foot spheres touch the ground exactly
#: (IK and IPOPT's constraint tolerance leave ~1e-7 m), so anything beyond a millimetre is a real penetration.
GROUND_TOLERANCE = 1e-3


# ---------------------------------------------------------------------------------------------------- targets
def check_target_values(target: object) -> JumpTarget:
    """``target`` as a JumpTarget with finite numbers (ValueError otherwise).

    ``JumpTarget.__post_init__`` already refuses NaN/inf, but a target can also arrive as something else (a dict, a
    duck-typed object) or be forged past ``__post_init__``; the planner must not hand NaN to IPOPT either way.
    """
    if not isinstance(target, JumpTarget):
        raise ValueError(f"target must be a JumpTarget, got {type(target).__name__}")
    for name in ("distance", "lateral", "height", "yaw"):
        value = getattr(target, name)
        if not isinstance(value, (int, float, np.floating, np.integer)) or not math.isfinite(float(value)):
            raise ValueError(f"JumpTarget.{name} must be a finite number, got {value!r}")
    return target


@dataclass(frozen=True)
class ReachLimits:
    """Upper bounds on one jump's CoM motion (every term an inequality, see ``from_robot``).

    ``v_max``: take-off CoM speed [m/s]; ``stance_travel``: CoM travel during the push [m]; ``t_flight``: the flight
    time bounds [s]; ``min_takeoff_vz``: the NLP's smallest take-off vertical speed [m/s]; ``slack``: the landing
    tolerance per axis [m] that a converged plan may still miss by.
    """

    v_max: float
    stance_travel: float
    t_flight: tuple[float, float]
    min_takeoff_vz: float
    slack: float
    speed_limit: float
    min_takeoff_com_z: float = 0.0  # the lowest take-off CoM height the NLP allows (PlannerCfg.min_com_height)
    v_kinematic: float = math.inf  # the joint-speed bound on the take-off CoM speed
    v_work: float = math.inf  # the torque bound: the work the joints can do in the longest stance

    @classmethod
    def from_robot(cls, robot: RobotModel, cfg: PlannerCfg, q_start: np.ndarray, base_start: np.ndarray) -> ReachLimits:
        """Bounds from the MJCF geometry and masses, the joint speed limit and the configured flight times.

        With the four feet planted and the trunk in its fixed orientation (the planner's model), the velocity of a body
        b of leg i is  v_b = sum_{j above b} qd_j a_j x (p_b - p_foot) - sum_{j below b} qd_j a_j x (p_foot - p_j)
        (the trunk: the second sum over all three joints), so |v_b| <= w (n_above |p_b - p_foot| + sum_below
        |p_foot - p_j|), each distance bounded by the link offsets (triangle inequality), w the joint speed limit.
        The CoM speed is at most the mass-weighted mean of these. The CoM travel during stance is bounded the same way:
        each body stays within its (bounded) distance of its planted foot.

        The torque limit bounds the speed through work: the take-off kinetic energy is at most what the joints can do,
        sum_j |tau_j| |qd_j| over the longest stance, plus the potential energy of the start CoM height (the CoM may
        end the push lower). For the A1 this gives ~37 m/s against ~22 m/s from the joint speeds, so the speed bound
        is the one that binds; both are kept and the smaller is used.
        """
        m = robot.model
        w = float(cfg.speed_limit) if cfg.speed_limit is not None else float(np.max(robot.speed_limit))
        data = mujoco.MjData(m)
        data.qpos[:3] = base_start
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        data.qpos[robot.qpos_adr] = q_start
        mujoco.mj_kinematics(m, data)

        trunk = robot.trunk_body_id
        leg_of_body: dict[int, tuple[int, list[int]]] = {}  # body -> (foot site, chain trunk->foot body)
        chains = []
        for sid in robot.foot_site_ids:
            chain = []
            b = int(m.site_bodyid[sid])
            while b != trunk:
                chain.append(b)
                b = int(m.body_parentid[b])
            chain.reverse()
            chains.append((sid, chain))
            for b in chain:
                leg_of_body[b] = (sid, chain)

        def to_foot(sid: int, chain: list[int], body: int) -> float:
            """Bound on |p_foot - origin of ``body``| (sum of the link offsets below it)."""
            below = chain[chain.index(body) + 1 :]
            return float(sum(np.linalg.norm(m.body_pos[b]) for b in below) + np.linalg.norm(m.site_pos[sid]))

        def hinge(b: int) -> bool:
            return bool(m.body_jntnum[b] > 0)

        # trunk (and bodies welded to it): all three joints of a leg are below it; any planted leg gives a bound
        trunk_origin_to_foot = min(
            float(np.linalg.norm(m.body_pos[chain[0]])) + to_foot(sid, chain, chain[0]) for sid, chain in chains
        )
        v_trunk = min(w * sum(to_foot(sid, chain, b) for b in chain if hinge(b)) for sid, chain in chains)
        total_mass = float(m.body_subtreemass[trunk])
        v_sum = 0.0
        travel_sum = 0.0
        for b in range(m.nbody):
            if m.body_mass[b] == 0.0 or not _in_subtree(m, b, trunk):
                continue
            mass = float(m.body_mass[b])
            if b in leg_of_body:
                sid, chain = leg_of_body[b]
                idx = chain.index(b)
                com_to_foot = float(np.linalg.norm(m.body_ipos[b])) + to_foot(sid, chain, b)
                n_above = sum(hinge(c) for c in chain[: idx + 1])
                below = sum(to_foot(sid, chain, c) for c in chain[idx + 1 :] if hinge(c))
                v_b = w * (n_above * com_to_foot + below)
                start_dist = float(np.linalg.norm(data.xipos[b] - data.site_xpos[sid]))
            else:  # the trunk and anything welded to it: translates with the trunk
                v_b = v_trunk
                com_to_foot = float(np.linalg.norm(m.body_ipos[b])) + trunk_origin_to_foot
                start_dist = max(float(np.linalg.norm(data.xipos[b] - data.site_xpos[sid])) for sid, _ in chains)
            v_sum += mass * v_b
            travel_sum += mass * (com_to_foot + start_dist)
        v_kinematic = v_sum / total_mass
        tau = np.asarray(robot.torque_limit, dtype=float) * float(cfg.torque_scale)
        work = float(np.sum(tau)) * w * float(cfg.t_stance_bounds[1])
        z_com_start = float(m.body_mass[1:] @ data.xipos[1:, 2]) / float(np.sum(m.body_mass[1:]))
        v_work = math.sqrt(2.0 * (work / total_mass + GRAVITY * max(z_com_start, 0.0)))
        return cls(
            v_max=min(v_kinematic, v_work),
            stance_travel=travel_sum / total_mass,
            t_flight=(float(cfg.t_flight_bounds[0]), float(cfg.t_flight_bounds[1])),
            min_takeoff_vz=float(cfg.min_takeoff_vz),
            slack=float(cfg.landing_tolerance),
            speed_limit=w,
            min_takeoff_com_z=max(float(getattr(cfg, "min_com_height", 0.0)), 0.0),
            v_kinematic=v_kinematic,
            v_work=v_work,
        )

    # the three limits, for the CoM displacement start -> touch-down
    def max_horizontal(self) -> float:
        """Stance travel plus the fastest take-off for the longest flight."""
        return self.stance_travel + self.v_max * self.t_flight[1] + math.sqrt(2.0) * self.slack

    def max_rise(self) -> float:
        """Stance travel plus the highest ballistic rise within the flight-time bounds (v_max all vertical)."""
        t_apex = min(max(self.v_max / GRAVITY, self.t_flight[0]), self.t_flight[1])
        return self.stance_travel + self.v_max * t_apex - 0.5 * GRAVITY * t_apex**2 + self.slack

    def min_landing_com_z(self) -> float:
        """Lowest touch-down CoM height: the lowest take-off CoM (above the ground and PlannerCfg.min_com_height),
        the slowest upward take-off, the longest flight (the NLP requires v_z >= min_takeoff_vz at take-off and T_f
        <= the upper bound)."""
        lo, hi = self.t_flight
        drop = min(self.min_takeoff_vz * t - 0.5 * GRAVITY * t**2 for t in (lo, hi))  # concave in t: an endpoint
        return self.min_takeoff_com_z + drop - self.slack


def _in_subtree(m: mujoco.MjModel, body: int, root: int) -> bool:
    while body not in (0, root):
        body = int(m.body_parentid[body])
    return body == root


def check_reachable(target: JumpTarget, limits: ReachLimits, com_start: np.ndarray, com_land: np.ndarray) -> None:
    """Raise InfeasibleJumpError (status ``Target_Out_Of_Reach``) for a target beyond ``limits``, before any solve."""
    delta = np.asarray(com_land, dtype=float) - np.asarray(com_start, dtype=float)
    horizontal = float(np.hypot(delta[0], delta[1]))
    why = (
        f"take-off CoM speed <= {limits.v_max:.1f} m/s (joint speed limit {limits.speed_limit:g} rad/s x the legs' "
        f"lever arms from the MJCF, feet planted: {limits.v_kinematic:.1f} m/s; work of the torque limits over the "
        f"longest stance: {limits.v_work:.1f} m/s), CoM travel in stance <= {limits.stance_travel:.2f} m (leg reach), "
        f"flight {limits.t_flight[0]:g}-{limits.t_flight[1]:g} s (PlannerCfg.t_flight_bounds)"
    )
    head = f"target out of reach (refused before solving): {target}"
    if horizontal > limits.max_horizontal():
        raise InfeasibleJumpError(
            f"{head} needs {horizontal:.2f} m of horizontal CoM travel, but at most {limits.max_horizontal():.1f} m "
            f"is possible ({why})",
            status="Target_Out_Of_Reach",
        )
    if delta[2] > limits.max_rise():
        raise InfeasibleJumpError(
            f"{head} needs the CoM {delta[2]:.2f} m higher, but at most {limits.max_rise():.1f} m is possible ({why})",
            status="Target_Out_Of_Reach",
        )
    if com_land[2] < limits.min_landing_com_z():
        raise InfeasibleJumpError(
            f"{head} lands the CoM at z = {com_land[2]:.2f} m, but a flight of at most {limits.t_flight[1]:g} s "
            f"(PlannerCfg.t_flight_bounds) from a take-off CoM at z >= {limits.min_takeoff_com_z:g} m drops it to "
            f"z >= {limits.min_landing_com_z():.2f} m at the lowest",
            status="Target_Out_Of_Reach",
        )


# ---------------------------------------------------------------------------------------------------- ground
def _footprint(contacts: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned rectangle (lo, hi) under a set of foot centres: ground the plan itself stands on."""
    xy = np.asarray(contacts, dtype=float)[:, :2]
    return xy.min(axis=0) - radius, xy.max(axis=0) + radius


_CORNERS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def _geom_low_points(m: mujoco.MjModel, g: int, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Candidate lowest points (T,P,3) of geom ``g`` at positions ``pos`` (T,3) and orientations ``rot`` (T,3,3):
    box corners, sphere/capsule bottoms, the corners of the local bounding box for other shapes (conservative)."""
    size = m.geom_size[g]
    down = np.array([0.0, 0.0, -1.0])
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return (pos + size[0] * down)[:, None, :]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        ends = pos[:, None, :] + np.array([-1.0, 1.0])[None, :, None] * (rot[:, :, 2] * size[1])[:, None, :]
        return ends + size[0] * down
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        local = _CORNERS * size[:3]
    else:
        local = m.geom_aabb[g, :3] + _CORNERS * m.geom_aabb[g, 3:]
    return pos[:, None, :] + np.einsum("tij,pj->tpi", rot, local)


def ground_violation(
    ref, robot: RobotModel, tolerance: float = GROUND_TOLERANCE, landing_slack: float | None = None
) -> str | None:
    """None if no collision geom of the robot is below the terrain at any sample of ``ref``, else a description.

    The terrain of a plan: the start ground (z = 0) under the start feet, the landing ground (the landing feet's
    height) under the landing feet, and in between a step whose edge the plan does not know, so there only the lower
    of the two grounds is certain. A point over the start (landing) footprint must be above the start (landing)
    ground; any point must be above the lower one. Geom poses come from MuJoCo's forward kinematics.

    ``landing_slack`` (default: the plan's own, ``knots["slack"]``): from touch-down on, the foot spheres may reach
    that much further down. The landing rows put the touch-down CoM within the slack xi of its target (per axis)
    with the landing posture fixed, so a plan the NLP accepted may stand its feet up to xi below the landing
    ground; refusing that (the 2 mm refusals of 0.6 m x 0.4 m onto 0.2 m) judged the plan by a row it was not given.
    Nothing else gets the slack: a knee, the trunk or a foot in stance or flight keeps the 1 mm.
    """
    if landing_slack is None:
        landing_slack = float(np.asarray(ref.knots.get("slack", 0.0)))
    landing_slack = max(0.0, landing_slack)
    m = robot.model
    data = mujoco.MjData(m)
    r = robot.foot_radius
    start_c = np.asarray(ref.knots["stance_contacts"], dtype=float)
    land_c = np.asarray(ref.knots["landing_contacts"], dtype=float)
    z_start = float(np.min(start_c[:, 2]) - r)
    z_land = float(np.min(land_c[:, 2]) - r)
    regions = [(*_footprint(start_c, r), z_start, "start ground"), (*_footprint(land_c, r), z_land, "landing ground")]
    geoms = np.flatnonzero(
        ((m.geom_contype != 0) | (m.geom_conaffinity != 0))
        & np.array([_in_subtree(m, int(b), robot.trunk_body_id) for b in m.geom_bodyid])
    )
    foot_bodies = {int(m.site_bodyid[s]) for s in robot.foot_site_ids}
    feet = {int(g) for g in geoms if int(m.geom_bodyid[g]) in foot_bodies and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE}
    n = ref.t.size
    landed = ref.t >= ref.t_touchdown - 1e-9  # (T,) samples at and after touch-down
    xpos = np.empty((n, m.ngeom, 3))
    xmat = np.empty((n, m.ngeom, 3, 3))
    for k in range(n):
        data.qpos[:3] = ref.base_pos[k]
        data.qpos[3:7] = ref.base_quat[k]
        data.qpos[robot.qpos_adr] = ref.joint_pos[k]
        mujoco.mj_kinematics(m, data)
        xpos[k] = data.geom_xpos
        xmat[k] = data.geom_xmat.reshape(-1, 3, 3)
    worst: tuple[float, int, int, str, np.ndarray] | None = None  # depth, sample, geom, ground name, point
    first: int | None = None
    for g in geoms:
        pts = _geom_low_points(m, int(g), xpos[:, g], xmat[:, g])  # (T,P,3)
        ground = np.full(pts.shape[:2], min(z_start, z_land))
        label = np.zeros(pts.shape[:2], dtype=int)  # 0: the lower ground, 1: start, 2: landing
        for idx, (lo, hi, z, _) in enumerate(regions, start=1):
            inside = np.all((pts[..., :2] >= lo) & (pts[..., :2] <= hi), axis=-1) & (z >= ground)
            ground[inside] = z
            label[inside] = idx
        depth = ground - pts[..., 2]
        allowed = np.full(n, tolerance)
        if int(g) in feet:
            allowed[landed] += landing_slack
        excess = depth - allowed[:, None]
        below = np.flatnonzero(excess.max(axis=1) > 0.0)
        if below.size == 0:
            continue
        first = int(below[0]) if first is None else min(first, int(below[0]))
        k, i = np.unravel_index(int(np.argmax(excess)), excess.shape)
        if worst is None or depth[k, i] > worst[0]:
            name = ("ground", *(reg[3] for reg in regions))[label[k, i]]
            worst = (float(depth[k, i]), int(k), int(g), name, pts[k, i])
    if worst is None:
        return None
    depth, k, g, name, point = worst
    phase = "stance" if ref.t[k] <= ref.t_takeoff else ("flight" if ref.t[k] < ref.t_touchdown else "landing")
    return (
        f"{m.geom(g).name or f'geom {g}'} {1e3 * depth:.0f} mm below the {name} (z = {point[2]:.3f} m at "
        f"x = {point[0]:.3f} m) at t = {ref.t[k]:.3f} s ({phase}); below the terrain from t = {ref.t[first]:.3f} s on"
    )


def check_ground(ref, robot: RobotModel, target: JumpTarget) -> None:
    """Raise InfeasibleJumpError (status ``Below_Ground``) if ``ref`` puts any body below the terrain."""
    problem = ground_violation(ref, robot)
    if problem is not None:
        raise InfeasibleJumpError(
            f"the plan for {target} goes through the ground: {problem}; refused (the NLP bounds the CoM height but "
            "not every body's, so a deep crouch or a long drop can put the trunk, knees or feet below the terrain)",
            status="Below_Ground",
        )
