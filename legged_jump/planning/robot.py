"""The robot as the planner sees it, read from the compiled MJCF (never typed twice).

Everything robot-specific the trajectory optimiser needs -- total mass, whole-body inertia, the whole-body CoM as a
function of the joint angles, foot positions and Jacobians, joint ranges and torque limits -- is derived here from
``mujoco.MjModel``. The kinematic tree is walked generically (body offsets, body quaternions, hinge axes), so a change
to the MJCF is picked up without editing this file.

Kinematic functions are written with CasADi operations so that the same code gives symbolic (SX) expressions for the
NLP and numeric values (``DM``) for checks and the initial guess. All positions are expressed in the *trunk frame*
(origin at the trunk body, axes aligned with the trunk): the planner keeps the trunk in its homing orientation, so the
trunk frame is parallel to the world frame and trunk-frame vectors are world vectors shifted by the trunk position.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from legged_jump.conventions import LEGS, quat_to_mat

if TYPE_CHECKING:
    import casadi as ca
else:

    class _CasadiOnFirstUse:
        """CasADi, imported when a kinematic expression is first built. Reading the robot from its MJCF (the env's
        feedforward torques, the deploy loop, an evaluation) needs MuJoCo only; CasADi (about half a second to
        import) is for the planner's symbolic kinematics and the numeric checks built from them."""

        def __getattr__(self, name: str) -> Any:
            import casadi

            globals()["ca"] = casadi  # the module itself from now on
            return getattr(casadi, name)

    ca = _CasadiOnFirstUse()

JOINTS_PER_LEG: tuple[str, ...] = ("hip", "thigh", "calf")

#: A1 motor speed limit [rad/s]. It is not part of the MJCF (MuJoCo has no joint speed limit), so it lives here as a
#: planner constant; a model may override it with ``<custom><numeric name="joint_speed_limit" data="..."/></custom>``.
JOINT_SPEED_LIMIT_DEFAULT = 21.0

#: Name of the keyframe that defines the homing posture.
HOME_KEY = "home"


def _axis_rotation(axis: np.ndarray, angle):
    """Rotation by ``angle`` about a fixed unit ``axis`` (Rodrigues); ``angle`` may be a CasADi symbol."""
    k = ca.DM([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.DM.eye(3) + ca.sin(angle) * k + (1.0 - ca.cos(angle)) * (k @ k)


@dataclass(frozen=True)
class _Body:
    """One body of the trunk-rooted tree, flattened for fast forward kinematics."""

    body_id: int
    parent: int  # index into the flattened list, -1 = trunk
    pos: np.ndarray  # offset in the parent frame
    rot: np.ndarray  # fixed rotation relative to the parent (body_quat)
    axis: np.ndarray | None  # hinge axis in the body frame, None for a welded body
    qidx: int  # index of the hinge in the 12-joint vector, -1 for a welded body
    mass: float
    ipos: np.ndarray  # CoM in the body frame


@dataclass(frozen=True)
class GroundProbe:
    """A point of a collision geom that the NLP keeps above the terrain (``RobotModel.ground_probes``)."""

    name: str
    body: int  # flattened body index, -1 = the trunk
    pos: np.ndarray  # point (sphere centre, face centre or box corner) in the body frame
    rot: np.ndarray  # the geom's rotation in the body frame
    shape: str  # "sphere" (lowest point one radius down), "face" (lowest corner of a box face), "point"
    size: np.ndarray  # sphere: (radius,); face: the half sizes across the face (0 along its normal)
    is_foot: bool  # a foot: it stands on the ground in stance, so it is only constrained in flight

    @property
    def radius(self) -> float:
        """Horizontal distance from the probe's (x, y) to the real lowest point, at most."""
        return float(np.linalg.norm(self.size)) if self.shape == "face" else 0.0


@dataclass
class RobotModel:
    """Planner view of a floating-base quadruped compiled from an MJCF file.

    Attributes are plain numpy values taken from the compiled model; the ``*_fn`` properties are CasADi functions
    built once per instance (they are cheap to call numerically and can be embedded into the NLP).
    """

    xml_path: Path
    model: mujoco.MjModel = field(repr=False)
    mass: float
    inertia_home: np.ndarray  # (3,3) whole-body inertia about the CoM at home [kg m^2]
    com_home: np.ndarray  # (3,) CoM relative to the trunk origin at home (trunk frame)
    q_home: np.ndarray  # (12,)
    base_height_home: float  # trunk origin above the ground in the home keyframe
    foot_radius: float
    q_lower: np.ndarray  # (12,)
    q_upper: np.ndarray  # (12,)
    torque_limit: np.ndarray  # (12,) symmetric actuator force range
    speed_limit: np.ndarray  # (12,)
    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray  # (12,) qpos addresses of the leg joints
    dof_adr: np.ndarray  # (12,) dof addresses of the leg joints
    foot_site_ids: tuple[int, ...]
    _bodies: tuple[_Body, ...] = field(repr=False)
    _foot_sites: tuple[tuple[int, np.ndarray], ...] = field(repr=False)  # (flattened body index, site pos)
    trunk_body_id: int = 1

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_mjcf(cls, xml_path: str | Path | None = None) -> RobotModel:
        """Compile the MJCF and extract everything the planner needs."""
        if xml_path is None:
            from legged_jump import A1_XML

            xml_path = A1_XML
        xml_path = Path(xml_path)
        model = mujoco.MjModel.from_xml_path(str(xml_path))
        return cls._from_model(model, xml_path)

    @classmethod
    def _from_model(cls, model: mujoco.MjModel, xml_path: Path) -> RobotModel:
        trunk = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        if trunk < 0:
            raise ValueError(f"{xml_path}: no body named 'trunk'")
        joint_names = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in JOINTS_PER_LEG)
        jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joint_names]
        if min(jids) < 0:
            missing = [n for n, j in zip(joint_names, jids, strict=True) if j < 0]
            raise ValueError(f"{xml_path}: missing joints {missing}")
        for j in jids:
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"{xml_path}: joint {model.joint(j).name} is not a hinge")
            if np.any(model.jnt_pos[j] != 0.0):
                raise ValueError(f"{xml_path}: joint {model.joint(j).name} has a non-zero pos (unsupported)")
        qidx_of_joint = {j: i for i, j in enumerate(jids)}

        bodies = cls._flatten_tree(model, trunk, qidx_of_joint)
        flat_index = {b.body_id: i for i, b in enumerate(bodies)}
        foot_sites = []
        site_ids = []
        for leg in LEGS:
            sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot")
            if sid < 0:
                raise ValueError(f"{xml_path}: missing site {leg}_foot")
            site_ids.append(sid)
            foot_sites.append((flat_index[int(model.site_bodyid[sid])], model.site_pos[sid].copy()))

        foot_radius = cls._foot_radius(model)
        q_home, base_height = cls._home(model, jids)
        torque_limit = cls._torque_limits(model, jids)
        mass = float(model.body_subtreemass[trunk])
        com_home, inertia = cls._home_inertia(model, trunk)
        speed = JOINT_SPEED_LIMIT_DEFAULT
        nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "joint_speed_limit")
        if nid >= 0:
            speed = float(model.numeric_data[model.numeric_adr[nid]])
        return cls(
            xml_path=xml_path,
            model=model,
            mass=mass,
            inertia_home=inertia,
            com_home=com_home,
            q_home=q_home,
            base_height_home=base_height,
            foot_radius=foot_radius,
            q_lower=model.jnt_range[jids, 0].copy(),
            q_upper=model.jnt_range[jids, 1].copy(),
            torque_limit=torque_limit,
            speed_limit=np.full(12, speed),
            joint_names=joint_names,
            qpos_adr=model.jnt_qposadr[jids].copy(),
            dof_adr=model.jnt_dofadr[jids].copy(),
            foot_site_ids=tuple(site_ids),
            _bodies=tuple(bodies),
            _foot_sites=tuple(foot_sites),
            trunk_body_id=trunk,
        )

    @staticmethod
    def _flatten_tree(model: mujoco.MjModel, trunk: int, qidx_of_joint: dict[int, int]) -> list[_Body]:
        """Bodies below the trunk in topological order (MuJoCo already numbers parents before children)."""
        bodies: list[_Body] = []
        index: dict[int, int] = {trunk: -1}
        for b in range(trunk + 1, model.nbody):
            parent = int(model.body_parentid[b])
            if parent not in index:
                continue  # not part of the robot subtree
            njnt = int(model.body_jntnum[b])
            if njnt > 1:
                raise ValueError(f"body {model.body(b).name}: more than one joint is unsupported")
            axis, qidx = None, -1
            if njnt == 1:
                j = int(model.body_jntadr[b])
                if j not in qidx_of_joint:
                    raise ValueError(f"body {model.body(b).name}: joint {model.joint(j).name} is not a leg joint")
                axis, qidx = model.jnt_axis[j].copy(), qidx_of_joint[j]
            index[b] = len(bodies)
            bodies.append(
                _Body(
                    body_id=b,
                    parent=index[parent],
                    pos=model.body_pos[b].copy(),
                    rot=quat_to_mat(model.body_quat[b]),
                    axis=axis,
                    qidx=qidx,
                    mass=float(model.body_mass[b]),
                    ipos=model.body_ipos[b].copy(),
                )
            )
        return bodies

    @staticmethod
    def _foot_radius(model: mujoco.MjModel) -> float:
        """Radius of the foot spheres (the contact point sits one radius below the foot centre)."""
        radii = []
        for leg in LEGS:
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")
            if gid < 0 or model.geom_type[gid] != mujoco.mjtGeom.mjGEOM_SPHERE:
                raise ValueError(f"missing sphere geom {leg}_foot")
            radii.append(float(model.geom_size[gid, 0]))
        if max(radii) - min(radii) > 1e-9:
            raise ValueError(f"foot radii differ: {radii}")
        return radii[0]

    @staticmethod
    def _home(model: mujoco.MjModel, jids: list[int]) -> tuple[np.ndarray, float]:
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
        if kid < 0:
            raise ValueError(f"no keyframe named {HOME_KEY!r}")
        qpos = model.key_qpos[kid]
        return qpos[model.jnt_qposadr[jids]].copy(), float(qpos[2])

    @staticmethod
    def _torque_limits(model: mujoco.MjModel, jids: list[int]) -> np.ndarray:
        """Symmetric torque bound per joint from the actuator force range (the tighter side if asymmetric)."""
        limits = np.full(12, np.inf)
        for a in range(model.nu):
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            j = int(model.actuator_trnid[a, 0])
            if j in jids and model.actuator_forcelimited[a]:
                lo, hi = model.actuator_forcerange[a]
                limits[jids.index(j)] = min(-lo, hi) * float(model.actuator_gear[a, 0])
        if not np.all(np.isfinite(limits)):
            raise ValueError("every leg joint needs a force-limited actuator")
        return limits

    @staticmethod
    def _home_inertia(model: mujoco.MjModel, trunk: int) -> tuple[np.ndarray, np.ndarray]:
        """CoM offset from the trunk origin and the whole-body inertia about the CoM, in the home keyframe."""
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY))
        data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        com = data.subtree_com[trunk].copy()
        inertia = np.zeros((3, 3))
        for b in range(trunk, model.nbody):
            r = data.ximat[b].reshape(3, 3)
            d = data.xipos[b] - com
            inertia += r @ np.diag(model.body_inertia[b]) @ r.T
            inertia += model.body_mass[b] * (d @ d * np.eye(3) - np.outer(d, d))
        return com - data.xpos[trunk], inertia

    # ------------------------------------------------------------------ kinematics (CasADi, symbolic or numeric)
    def _frames(self, q) -> list[tuple]:
        """(position, rotation) of every flattened body in the trunk frame for joint vector ``q``."""
        frames: list[tuple] = []
        for b in self._bodies:
            if b.parent < 0:
                p_par, r_par = ca.DM.zeros(3), ca.DM.eye(3)
            else:
                p_par, r_par = frames[b.parent]
            p = p_par + r_par @ ca.DM(b.pos)
            r = r_par @ ca.DM(b.rot)
            if b.axis is not None:
                r = r @ _axis_rotation(b.axis, q[b.qidx])
            frames.append((p, r))
        return frames

    def feet_expr(self, q):
        """Foot-centre positions (3x4, columns FR, FL, RR, RL) in the trunk frame."""
        frames = self._frames(q)
        cols = [frames[i][0] + frames[i][1] @ ca.DM(pos) for i, pos in self._foot_sites]
        return ca.horzcat(*cols)

    def com_expr(self, q):
        """Whole-body CoM relative to the trunk origin (trunk frame); the legs are ~60 % of the A1's mass."""
        frames = self._frames(q)
        trunk_mass = float(self.model.body_mass[self.trunk_body_id])
        acc = trunk_mass * ca.DM(self.model.body_ipos[self.trunk_body_id])
        for b, (p, r) in zip(self._bodies, frames, strict=True):
            acc = acc + b.mass * (p + r @ ca.DM(b.ipos))
        return acc / self.mass

    def angular_momentum_expr(self, q, qd):
        """Whole-body angular momentum about the CoM (3, trunk = world axes) with the trunk not rotating.

        The legs' own momentum: sum_b m_b (c_b - c) x dc_b/dt + I_b omega_b over the leg links (their CoM speeds
        relative to the trunk; the trunk's linear velocity drops out about the whole-body CoM). The centroidal plan
        assumed it zero; with it, a plan can keep the trunk's attitude (the ground's moment about the CoM equals its
        rate of change) and bound what is left at lift-off, which turns the trunk in flight once the legs stop.
        Built per leg (3 joints each: small derivatives) as L = sum_legs h_leg - c x P with h_leg the leg's momentum
        about the trunk origin and P the legs' total linear momentum relative to the trunk.
        """
        h, p = self._leg_momentum_fn(q, qd)
        return h - ca.cross(self.com_expr(q), p)

    @cached_property
    def _leg_momentum_fn(self) -> ca.Function:
        """q, qd (12) -> (sum of the legs' angular momenta about the trunk origin, their linear momentum), trunk
        frame, trunk at rest; each leg's part is differentiated with respect to its own three joints only."""
        q = ca.SX.sym("q", 12)
        qd = ca.SX.sym("qd", 12)
        frames = self._frames(q)
        omega: list = []
        h = ca.SX.zeros(3)
        p_lin = ca.SX.zeros(3)
        for b, (pos, rot) in zip(self._bodies, frames, strict=True):
            w = omega[b.parent] if b.parent >= 0 else ca.SX.zeros(3)
            if b.axis is not None:
                w = w + (rot @ ca.DM(b.axis)) * qd[b.qidx]
            omega.append(w)
            leg = self._leg_of_body(b)
            if leg < 0:
                continue  # welded to the trunk: at rest with it
            c_b = pos + rot @ ca.DM(b.ipos)
            sl = slice(3 * leg, 3 * leg + 3)
            v_b = ca.jacobian(c_b, q[sl]) @ qd[sl]
            r_in = rot @ ca.DM(quat_to_mat(self.model.body_iquat[b.body_id]))
            inertia = r_in @ ca.diag(ca.DM(self.model.body_inertia[b.body_id])) @ r_in.T
            h = h + b.mass * ca.cross(c_b, v_b) + inertia @ w
            p_lin = p_lin + b.mass * v_b
        return ca.Function("leg_momentum", [q, qd], [h, p_lin])

    def _leg_of_body(self, body: _Body) -> int:
        """Leg index (0..3) of a body below a leg joint, -1 for a body welded to the trunk."""
        b = body
        while b.qidx < 0:
            if b.parent < 0:
                return -1
            b = self._bodies[b.parent]
        return b.qidx // 3

    @cached_property
    def angular_momentum_fn(self) -> ca.Function:
        """q (12), qd (12) -> angular momentum about the CoM (3) with the trunk not rotating [kg m^2/s]."""
        q = ca.SX.sym("q", 12)
        qd = ca.SX.sym("qd", 12)
        return ca.Function("ang_mom", [q, qd], [self.angular_momentum_expr(q, qd)], ["q", "qd"], ["L"])

    @cached_property
    def feet_fn(self) -> ca.Function:
        """q (12) -> foot centres (3x4) in the trunk frame."""
        q = ca.SX.sym("q", 12)
        return ca.Function("feet", [q], [self.feet_expr(q)], ["q"], ["feet"])

    @cached_property
    def com_fn(self) -> ca.Function:
        """q (12) -> CoM relative to the trunk origin (3)."""
        q = ca.SX.sym("q", 12)
        return ca.Function("com_rel", [q], [self.com_expr(q)], ["q"], ["com"])

    @cached_property
    def leg_jacobian_fn(self) -> ca.Function:
        """q_leg (3), leg index -> d foot / d q_leg (3x3); one function per leg stacked as outputs."""
        q = ca.SX.sym("q", 12)
        feet = self.feet_expr(q)
        jacs = [ca.jacobian(feet[:, i], q[3 * i : 3 * i + 3]) for i in range(4)]
        return ca.Function("leg_jac", [q], jacs, ["q"], [f"J_{leg}" for leg in LEGS])

    def joint_torques_expr(self, q, forces, contact_offset: np.ndarray | None = None):
        """Quasi-static joint torques that balance ground forces: tau_leg = -J_leg(q)^T f_leg.

        ``forces`` is 3x4 (ground reaction on each foot, world = trunk axes). Leg inertia and gravity are neglected,
        as in the centroidal model. ``contact_offset`` (3,) moves the point the force acts on from the foot centre by
        a world-frame offset (the sphere's bottom, ``(0, 0, -foot_radius)``, is where MuJoCo's contact acts): each
        joint then also balances the moment ``axis . (offset x f)`` (about 1.5 N m on the calves of the 0.8 m push).
        """
        feet = self.feet_expr(q)
        taus = [-(ca.jacobian(feet[:, i], q[3 * i : 3 * i + 3]).T @ forces[:, i]) for i in range(4)]
        if contact_offset is not None:
            off = ca.DM(np.asarray(contact_offset, dtype=float))
            frames = self._frames(q)
            axes = {b.qidx: frames[j][1] @ ca.DM(b.axis) for j, b in enumerate(self._bodies) if b.axis is not None}
            for i in range(4):
                moment = ca.cross(off, forces[:, i])
                extra = ca.vertcat(*[ca.dot(axes[3 * i + j], moment) for j in range(3)])
                taus[i] = taus[i] - extra
        return ca.vertcat(*taus)

    @cached_property
    def torque_fn(self) -> ca.Function:
        """q (12), f (3x4) -> tau (12)."""
        q = ca.SX.sym("q", 12)
        f = ca.SX.sym("f", 3, 4)
        return ca.Function("tau", [q, f], [self.joint_torques_expr(q, f)], ["q", "f"], ["tau"])

    @cached_property
    def ground_probes(self) -> tuple[GroundProbe, ...]:
        """The points whose height above the terrain the NLP constrains: the lowest points of every collision geom.

        Read from the MJCF's collision geoms (``contype``/``conaffinity`` non-zero) below the trunk, so they are the
        geoms ``checks.ground_violation`` judges a plan by:

        * a sphere: its bottom (the feet; ``is_foot`` when a foot site sits on its body);
        * a box welded to the trunk (the trunk itself; the trunk keeps its homing orientation): its lowest corners,
          exactly;
        * a box on a leg (thigh, calf): its two end faces along the longest axis; each face's lowest corner is
          ``centre_z - sum_i |R_zi| s_i`` over the face's two half sizes, with ``|x|`` smoothed as
          ``sqrt(x^2 + eps^2)`` (at most ``eps * sum s_i`` = 0.3 mm too low: conservative) so the row is smooth.
          Its horizontal position is the face centre, off the real corner by at most ``radius`` (the face's
          half-diagonal), which the NLP's terrain grows by.
        * a capsule: the bottoms of its two end spheres.
        """
        m = self.model
        flat = {b.body_id: i for i, b in enumerate(self._bodies)}
        foot_bodies = {int(m.site_bodyid[s]) for s in self.foot_site_ids}
        feet_on: dict[int, list[tuple[np.ndarray, float]]] = {}  # body -> foot sphere centres in its frame, radii
        for g in range(m.ngeom):
            fb = int(m.geom_bodyid[g])
            if fb in foot_bodies and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and m.body_jntnum[fb] == 0:
                parent = int(m.body_parentid[fb])
                centre = m.body_pos[fb] + quat_to_mat(m.body_quat[fb]) @ m.geom_pos[g]
                feet_on.setdefault(parent, []).append((centre, float(m.geom_size[g, 0])))
        probes: list[GroundProbe] = []
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            if (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0) or (body != self.trunk_body_id and body not in flat):
                continue
            name = m.geom(g).name or f"geom{g}"
            idx = flat.get(body, -1)
            welded = idx < 0 or not any(
                self._bodies[j].axis is not None for j in self._ancestors(idx)
            )
            kind, size = int(m.geom_type[g]), m.geom_size[g]
            pos, rot = m.geom_pos[g].copy(), quat_to_mat(m.geom_quat[g])
            if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                probes.append(GroundProbe(name, idx, pos, rot, "sphere", np.array([size[0]]), body in foot_bodies))
            elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
                for sgn in (-1.0, 1.0):
                    end = pos + rot @ np.array([0.0, 0.0, sgn * size[1]])
                    probes.append(GroundProbe(f"{name} end", idx, end, rot, "sphere", np.array([size[0]]), False))
            elif kind == mujoco.mjtGeom.mjGEOM_BOX and welded:
                corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * size[:3]
                world = corners @ (self._welded_rotation(idx) @ rot).T
                for c in corners[world[:, 2] <= world[:, 2].min() + 1e-9]:
                    probes.append(GroundProbe(f"{name} corner", idx, pos + rot @ c, rot, "point", np.zeros(0), False))
            elif kind == mujoco.mjtGeom.mjGEOM_BOX:
                axis = int(np.argmax(size[:3]))
                others = [i for i in range(3) if i != axis]
                for sgn in (-1.0, 1.0):
                    centre = pos + rot @ (sgn * size[axis] * np.eye(3)[axis])
                    face = np.zeros(3)
                    face[others[0]], face[others[1]] = size[others[0]], size[others[1]]
                    if any(
                        np.linalg.norm(centre - c) < 1e-9 and np.linalg.norm(face) < r for c, r in feet_on.get(body, [])
                    ):
                        # the calf's lower end: within a foot radius of a foot centre, so above the ground whenever
                        # that foot's sphere is (the foot's own row); a margin on it would lift the standing foot
                        continue
                    probes.append(GroundProbe(f"{name} end", idx, centre, rot, "face", face, False))
            else:
                raise ValueError(f"collision geom {name}: type {kind} is not supported by the planner's ground rows")
        return tuple(probes)

    def _ancestors(self, idx: int) -> list[int]:
        """Flattened indices from body ``idx`` up to (not including) the trunk."""
        out = []
        while idx >= 0:
            out.append(idx)
            idx = self._bodies[idx].parent
        return out

    def _welded_rotation(self, idx: int) -> np.ndarray:
        """Rotation of a body welded to the trunk, in the trunk frame (product of the fixed body rotations)."""
        rot = np.eye(3)
        for j in reversed(self._ancestors(idx)):
            rot = rot @ self._bodies[j].rot
        return rot

    def ground_probe_expr(self, q, eps: float = 1e-2):
        """Lowest heights (P,) and horizontal positions (2,P) of the ground probes, trunk frame, for joints ``q``."""
        frames = self._frames(q)
        zs, xys = [], []
        for pr in self.ground_probes:
            p_b, r_b = (ca.DM.zeros(3), ca.DM.eye(3)) if pr.body < 0 else frames[pr.body]
            centre = p_b + r_b @ ca.DM(pr.pos)
            if pr.shape == "sphere":
                low = centre[2] - float(pr.size[0])
            elif pr.shape == "face":
                r_g = r_b @ ca.DM(pr.rot)
                low = centre[2] - sum(
                    ca.sqrt(r_g[2, i] ** 2 + eps**2) * float(pr.size[i]) for i in range(3) if pr.size[i] > 0.0
                )
            else:
                low = centre[2]
            zs.append(low)
            xys.append(centre[0:2])
        return ca.vertcat(*zs), ca.horzcat(*xys)

    # ------------------------------------------------------------------ numeric helpers
    def feet(self, q: np.ndarray) -> np.ndarray:
        """Numeric foot centres (4,3) in the trunk frame."""
        return np.asarray(self.feet_fn(np.asarray(q, dtype=float))).T

    def com_rel(self, q: np.ndarray) -> np.ndarray:
        """Numeric CoM offset from the trunk origin (3,)."""
        return np.asarray(self.com_fn(np.asarray(q, dtype=float))).ravel()

    def torques(self, q: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """Numeric joint torques (12,) for ground forces ``forces`` (4,3)."""
        return np.asarray(self.torque_fn(np.asarray(q, dtype=float), np.asarray(forces, dtype=float).T)).ravel()

    def inverse_dynamics(
        self,
        t: np.ndarray,
        base_pos: np.ndarray,
        joint_pos: np.ndarray,
        grf: np.ndarray,
        breaks: tuple[float, ...] = (),
        friction_vel: float = 0.1,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Joint torques the compiled MJCF needs to follow a planned motion under the planned ground forces.

        ``mj_inverse`` along the samples (trunk in its homing orientation at ``base_pos`` (T,3), joints
        ``joint_pos`` (T,12), ground forces ``grf`` (T,4,3) applied at the real contact points, one foot radius below
        the foot centres, where MuJoCo's sphere-plane contact acts). Unlike the centroidal -J^T f this contains the
        rotor armature times the joint acceleration, the legs' own inertia and weight, joint damping and Coulomb
        friction (smoothed over ``friction_vel`` rad/s): what the launch really costs the motors.

        Velocities and accelerations are finite differences of the samples within each segment between the
        ``breaks`` (take-off, touch-down): the planned joint speeds jump there (the flight path starts at rest),
        and differencing across the jump would put an impulse into the torques. Returns the joint torques (T,12)
        and the residual generalized force on the free trunk joint (T,6): what the plan's forces leave
        unbalanced because the centroidal model ignores the legs' momentum (zero for a dynamically consistent plan).
        """
        m = self._id_model
        d = mujoco.MjData(m)
        t = np.asarray(t, dtype=float)
        base_pos = np.asarray(base_pos, dtype=float)
        joint_pos = np.asarray(joint_pos, dtype=float)
        n = t.size
        seg = np.searchsorted(np.asarray(sorted(breaks), dtype=float), t, side="left")  # sample at a break: before
        base_vel, base_acc = np.zeros_like(base_pos), np.zeros_like(base_pos)
        qd, qdd = np.zeros_like(joint_pos), np.zeros_like(joint_pos)
        for s in np.unique(seg):
            idx = np.flatnonzero(seg == s)
            if s > 0 and idx[0] > 0:
                idx = np.concatenate([[idx[0] - 1], idx])  # the segment starts at the break sample
            if idx.size < 3:
                continue
            ts = t[idx]
            for pos, vel, acc in ((base_pos, base_vel, base_acc), (joint_pos, qd, qdd)):
                v = np.gradient(pos[idx], ts, axis=0, edge_order=1)
                a = np.gradient(v, ts, axis=0, edge_order=1)
                own = seg[idx] == s
                vel[idx[own]] = v[own]
                acc[idx[own]] = a[own]
        tau = np.zeros((n, 12))
        residual = np.zeros((n, 6))
        qfrc = np.zeros(m.nv)
        calf_bodies = [int(m.site_bodyid[sid]) for sid in self.foot_site_ids]
        for k in range(n):
            d.qpos[:3] = base_pos[k]
            d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
            d.qpos[self.qpos_adr] = joint_pos[k]
            d.qvel[:] = 0.0
            d.qvel[:3] = base_vel[k]
            d.qvel[self.dof_adr] = qd[k]
            d.qacc[:] = 0.0
            d.qacc[:3] = base_acc[k]
            d.qacc[self.dof_adr] = qdd[k]
            mujoco.mj_inverse(m, d)
            qfrc[:] = 0.0
            for i, (sid, body) in enumerate(zip(self.foot_site_ids, calf_bodies, strict=True)):
                point = d.site_xpos[sid] - np.array([0.0, 0.0, self.foot_radius])
                mujoco.mj_applyFT(m, d, np.asarray(grf[k, i], dtype=float), np.zeros(3), point, body, qfrc)
            need = d.qfrc_inverse - qfrc  # actuators' share of the generalized force
            tau[k] = need[self.dof_adr] + self._frictionloss * np.tanh(qd[k] / friction_vel)
            residual[k] = need[:6]
        return tau, residual

    @cached_property
    def _id_model(self) -> mujoco.MjModel:
        """The robot without constraints (frictionloss is added explicitly; the ground is replaced by the plan's
        forces), for ``mj_inverse``."""
        m = copy.copy(self.model)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        return m

    @cached_property
    def _frictionloss(self) -> np.ndarray:
        return self.model.dof_frictionloss[self.dof_adr].copy()

    @cached_property
    def armature(self) -> np.ndarray:
        """Reflected rotor inertia per leg joint (12,) [kg m^2]: the torque armature x qdd moves no link."""
        return self.model.dof_armature[self.dof_adr].copy()

    def leg_ik(self, feet_target: np.ndarray, q0: np.ndarray | None = None, tol: float = 1e-10) -> np.ndarray:
        """Numeric IK: joint angles (12,) putting the foot centres at ``feet_target`` (4,3, trunk frame).

        Damped Newton on each leg's 3x3 Jacobian, clamped to the joint range; raises ``ValueError`` if a foot is out
        of reach (residual above 1e-6 m), so that an impossible landing polygon is reported rather than planned.
        """
        q = (self.q_home if q0 is None else np.asarray(q0, dtype=float)).copy()
        target = np.asarray(feet_target, dtype=float)
        for _ in range(100):
            err = target - self.feet(q)
            if np.max(np.abs(err)) < tol:
                break
            jacs = self.leg_jacobian_fn(q)
            for i in range(4):
                jac = np.asarray(jacs[i])
                dq = np.linalg.solve(jac.T @ jac + 1e-9 * np.eye(3), jac.T @ err[i])
                q[3 * i : 3 * i + 3] += dq
            q = np.clip(q, self.q_lower, self.q_upper)
        residual = float(np.max(np.abs(target - self.feet(q))))
        if residual > 1e-6:
            raise ValueError(f"IK: feet {np.round(target, 4).tolist()} out of reach (residual {residual:.2e} m)")
        return q

    def stance_ik(self, com: np.ndarray, contacts: np.ndarray, q0: np.ndarray | None = None) -> np.ndarray:
        """Joint angles (12,) that place the whole-body CoM at ``com`` with the feet on ``contacts`` (4,3, world).

        The trunk keeps the homing orientation; its position follows from ``com - com_rel(q)``. Fixed-point iteration
        converges in a few steps because the CoM moves only weakly with the joint angles.
        """
        q = (self.q_home if q0 is None else np.asarray(q0, dtype=float)).copy()
        for _ in range(50):
            base = np.asarray(com) - self.com_rel(q)
            q_new = self.leg_ik(np.asarray(contacts) - base, q)
            if np.max(np.abs(q_new - q)) < 1e-10:
                return q_new
            q = q_new
        return q

    def fingerprint(self) -> dict:
        """The robot numbers the plan depends on (for the cache hash and the reference metadata)."""
        return {
            "xml": self.xml_path.name,
            "mass": round(self.mass, 9),
            "inertia_home": np.round(self.inertia_home, 9).tolist(),
            "com_home": np.round(self.com_home, 9).tolist(),
            "q_home": np.round(self.q_home, 9).tolist(),
            "base_height_home": round(self.base_height_home, 9),
            "foot_radius": round(self.foot_radius, 9),
            "q_lower": np.round(self.q_lower, 9).tolist(),
            "q_upper": np.round(self.q_upper, 9).tolist(),
            "torque_limit": np.round(self.torque_limit, 9).tolist(),
            "speed_limit": np.round(self.speed_limit, 9).tolist(),
            "kinematics_sha": self._kinematics_digest(),
        }

    def _kinematics_digest(self) -> str:
        """Short digest of the tree geometry and link masses (changes whenever FK or the CoM map would)."""
        items = [
            (
                b.parent,
                np.round(b.pos, 9).tolist(),
                np.round(b.rot, 9).tolist(),
                None if b.axis is None else b.axis.tolist(),
                b.qidx,
                round(b.mass, 9),
                np.round(b.ipos, 9).tolist(),
            )
            for b in self._bodies
        ]
        items.append([np.round(p, 9).tolist() for _, p in self._foot_sites])
        return hashlib.sha256(json.dumps(items).encode()).hexdigest()[:16]


_DEFAULT_ROBOT: RobotModel | None = None


def default_robot() -> RobotModel:
    """The A1 compiled from ``legged_jump.A1_XML``, built once per process."""
    global _DEFAULT_ROBOT
    if _DEFAULT_ROBOT is None:
        _DEFAULT_ROBOT = RobotModel.from_mjcf()
    return _DEFAULT_ROBOT


_ROBOTS: dict[Path, RobotModel] = {}


def robot_from_file(xml_path: str | Path) -> RobotModel:
    """The planner's model of the robot in ``xml_path`` (a task's ``asset.file``), built once per file and process.

    The task's plan, its feedforward and the deploy loop all take the robot from here, so a task that names another
    MJCF (a variant of the A1, a second robot) is planned for the body it simulates; the A1's file gives
    :func:`default_robot` itself.
    """
    from legged_jump import A1_XML

    path = Path(xml_path).resolve()
    if path == Path(A1_XML).resolve():
        return default_robot()
    if path not in _ROBOTS:
        _ROBOTS[path] = RobotModel.from_mjcf(path)
    return _ROBOTS[path]


class BatchKinematics:
    """Vectorised numeric kinematics over many configurations (the initial guess needs ~100 IKs in milliseconds).

    Wraps ``Function.map`` of the robot's CasADi functions; arrays are (n, 12) joint vectors.
    """

    def __init__(self, robot: RobotModel, n: int) -> None:
        self.robot = robot
        self.n = n
        q = ca.SX.sym("q", 12)
        feet = robot.feet_expr(q)
        jac = ca.vertcat(*[ca.reshape(ca.jacobian(feet[:, i], q[3 * i : 3 * i + 3]), 9, 1) for i in range(4)])
        fn = ca.Function("kin", [q], [ca.reshape(feet, 12, 1), robot.com_expr(q), jac])
        self._fn = fn.map(n)

    def __call__(self, qs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Feet (n,4,3), CoM offset (n,3), leg Jacobians (n,4,3,3) for joint vectors ``qs`` (n,12)."""
        feet, com, jac = self._fn(np.asarray(qs, dtype=float).T)
        feet = np.asarray(feet).T.reshape(self.n, 4, 3)
        jac = np.asarray(jac).T.reshape(self.n, 4, 3, 3).transpose(0, 1, 3, 2)  # column-major 3x3 blocks
        return feet, np.asarray(com).T, jac

    def stance_ik(self, com: np.ndarray, contacts: np.ndarray, q0: np.ndarray, iters: int = 30) -> np.ndarray:
        """Batched version of :meth:`RobotModel.stance_ik` (same fixed point, Newton steps for all knots at once)."""
        q = np.array(np.broadcast_to(q0, (self.n, 12)), dtype=float)
        lo, hi = self.robot.q_lower, self.robot.q_upper
        for _ in range(iters):
            feet, com_rel, jac = self(q)
            base = com - com_rel
            err = contacts[None] - base[:, None, :] - feet  # (n,4,3)
            if np.max(np.abs(err)) < 1e-10:
                break
            dq = np.linalg.solve(jac + 1e-9 * np.eye(3), err[..., None])[..., 0]  # (n,4,3)
            q = np.clip(q + dq.reshape(self.n, 12), lo, hi)
        return q
