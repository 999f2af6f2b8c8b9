"""RABBIT's rigid-body model on Drake's MultibodyPlant (reference notes, sections 1-3).

Public coordinates are q = (q31, q32, q41, q42, q1): stance hip, swing hip,
stance knee, swing knee (relative angles) and the torso's absolute angle,
all counter-clockwise positive. The plants use their own joint coordinates
(angles along the chain stance foot -> stance tibia -> stance femur -> torso
-> swing femur -> swing tibia); `JOINTS` is the one place that relates the two.

Every method accepts float arrays or object arrays of AutoDiffXd and returns
the same kind, so the zero dynamics and gait design can be differentiated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.geometry import Cylinder, SceneGraph, Sphere
from pydrake.math import RigidTransform, RigidTransform_, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    JacobianWrtVariable,
    MultibodyForces,
    MultibodyForces_,
    PrismaticJoint,
    RevoluteJoint,
    RotationalInertia,
    RotationalInertia_,
    SpatialInertia,
    SpatialInertia_,
)
from scipy.linalg import lapack

from . import autodiff
from .autodiff import as_autodiff, is_autodiff, matmul
from .params import MODEL_PARAMETERS, RabbitParams

NQ = 5
NU = 4
COORDINATE_NAMES = ("q31", "q32", "q41", "q42", "q1")

# Relabelling at impact: swap the legs (reference notes, section 1).
R = np.array(
    [
        [0, 1, 0, 0, 0],
        [1, 0, 0, 0, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 1, 0, 0],
        [0, 0, 0, 0, 1],
    ],
    dtype=float,
)
# Actuated coordinates: the four relative joint angles.
B = np.vstack([np.eye(NU), np.zeros((1, NU))])
# Phase variable theta = c q: minus the angle of the hip-to-stance-foot line.
c = np.array([-1.0, 0.0, -0.5, 0.0, -1.0])
H0 = np.hstack([np.eye(NU), np.zeros((NU, 1))])
H = np.vstack([H0, c])
H_inv = np.linalg.inv(H)

# Each revolute joint of the chain: (name, parent body, child body, joint
# angle as a row over q). Positive rotation about -y is counter-clockwise in
# the x-z plane seen with x to the right and z up. Leg link frames sit at the
# upper joint with the link along -z; the torso frame sits at the hip, +z up.
JOINTS = (
    ("stance_ankle", None, "stance_tibia", (1, 0, 1, 0, 1)),  # stance tibia, absolute
    ("stance_knee", "stance_tibia", "stance_femur", (0, 0, -1, 0, 0)),
    ("stance_hip", "stance_femur", "torso", (-1, 0, 0, 0, 0)),
    ("swing_hip", "torso", "swing_femur", (0, 1, 0, 0, 0)),
    ("swing_knee", "swing_femur", "swing_tibia", (0, 0, 0, 1, 0)),
)
AXIS = np.array([0.0, -1.0, 0.0])
LEG_COLOURS = {"stance": (0.80, 0.25, 0.20, 1.0), "swing": (0.20, 0.35, 0.80, 1.0)}


def solve_spd(D: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """D^-1 rhs for a symmetric positive definite D (LAPACK posv: the simulation's hot path)."""
    _, x, info = lapack.dposv(D, rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f"mass matrix is not positive definite (LAPACK info {info})")
    return x


def solve(A: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """A^-1 rhs for a general square A (LAPACK gesv)."""
    _, _, x, info = lapack.dgesv(A, rhs)
    if info != 0:
        raise np.linalg.LinAlgError(f"singular matrix (LAPACK info {info})")
    return x


def _congruence(T: np.ndarray, M) -> np.ndarray:
    """T' M T (a mass matrix in new coordinates)."""
    return matmul(matmul(T.T, M), T)


def _link(params: RabbitParams, body: str) -> tuple[float, float, float, float]:
    kind = body.split("_")[-1]
    return (
        getattr(params, f"{kind}_mass"),
        getattr(params, f"{kind}_length"),
        getattr(params, f"{kind}_inertia"),
        getattr(params, f"{kind}_com"),
    )


def build_rabbit_plant(
    params: RabbitParams,
    floating: bool,
    scene_graph: SceneGraph | None = None,
    plant: MultibodyPlant | None = None,
) -> MultibodyPlant:
    """Adds RABBIT to `plant` (a new continuous plant when None) and finalises it.

    The chain is rooted at the foot of the leg called "stance". Pinned: that
    foot is fixed at the world origin. Floating: the foot slides on prismatic
    x and z joints, so positions are (x_foot, z_foot, chain angles).
    With a scene graph, links get visual geometry (for animation).
    """
    if plant is None:
        plant = MultibodyPlant(0.0)
    if scene_graph is not None and not plant.geometry_source_is_registered():
        plant.RegisterAsSourceForSceneGraph(scene_graph)
    bodies = {}
    for name in ("stance_tibia", "stance_femur", "torso", "swing_femur", "swing_tibia"):
        mass, length, inertia, com = _link(params, name)
        sign = 1.0 if name == "torso" else -1.0
        p_com = np.array([0.0, 0.0, sign * com])
        bodies[name] = plant.AddRigidBody(
            name,
            SpatialInertia.MakeFromCentralInertia(mass, p_com, RotationalInertia(inertia, inertia, inertia)),
        )
        if scene_graph is not None:
            colour = LEG_COLOURS.get(name.split("_")[0], (0.6, 0.6, 0.6, 1.0))
            radius = 0.04 if name == "torso" else 0.025
            X = RigidTransform(p=[0.0, 0.0, sign * length / 2])
            plant.RegisterVisualGeometry(
                bodies[name], X, Cylinder(radius, length), f"{name}_visual", np.array(colour)
            )
            if name.endswith("tibia"):
                plant.RegisterVisualGeometry(
                    bodies[name],
                    RigidTransform(p=[0, 0, -length]),
                    Sphere(0.03),
                    f"{name}_foot",
                    np.array(colour),
                )
    lf, lt = params.femur_length, params.tibia_length
    if floating:
        massless = SpatialInertia.Zero()
        base_x = plant.AddRigidBody("foot_base_x", massless)
        base_z = plant.AddRigidBody("foot_base_z", massless)
        plant.AddJoint(PrismaticJoint("foot_x", plant.world_frame(), base_x.body_frame(), [1.0, 0.0, 0.0]))
        plant.AddJoint(PrismaticJoint("foot_z", base_x.body_frame(), base_z.body_frame(), [0.0, 0.0, 1.0]))
        root_frame = base_z.body_frame()
    else:
        root_frame = plant.world_frame()
    for name, parent, child, _ in JOINTS:
        if parent is None:
            frame_on_parent = root_frame
        elif parent.endswith("femur") and child.endswith("tibia"):
            frame_on_parent = plant.AddFrame(_offset_frame(bodies[parent], f"{parent}_knee", -lf))
        else:
            frame_on_parent = bodies[parent].body_frame()
        if child.endswith("tibia") and parent is None:
            frame_on_child = plant.AddFrame(_offset_frame(bodies[child], f"{child}_foot_frame", -lt))
        elif child.endswith("femur") and parent.endswith("tibia"):
            frame_on_child = plant.AddFrame(_offset_frame(bodies[child], f"{child}_knee", -lf))
        else:
            frame_on_child = bodies[child].body_frame()
        plant.AddJoint(RevoluteJoint(name, frame_on_parent, frame_on_child, AXIS))
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -params.gravity])
    plant.Finalize()
    return plant


def _offset_frame(body, name: str, z: float):
    from pydrake.multibody.tree import FixedOffsetFrame

    return FixedOffsetFrame(name, body.body_frame(), RigidTransform(RotationMatrix(), [0, 0, z]))


def coordinate_map(plant: MultibodyPlant) -> np.ndarray:
    """Constant matrix T with plant positions = T q_e (the one map between the two).

    q_e = q for the pinned plant and (q, x_foot, z_foot) for the floating one;
    velocities map with the same matrix.
    """
    n = plant.num_positions()
    floating = n == NQ + 2
    T = np.zeros((n, NQ + 2 if floating else NQ))
    for name, _, _, row in JOINTS:
        T[plant.GetJointByName(name).position_start(), :NQ] = row
    if floating:
        T[plant.GetJointByName("foot_x").position_start(), NQ] = 1.0
        T[plant.GetJointByName("foot_z").position_start(), NQ + 1] = 1.0
    return T


class SupportTerms(NamedTuple):
    """Everything single support needs at one state, from one plant update."""

    D: np.ndarray  # mass matrix
    Cv: np.ndarray  # C(q, q') q'
    G: np.ndarray  # dV/dq
    J_com: np.ndarray  # CoM Jacobian (2 x 5)
    com_bias: np.ndarray  # J_com' q'
    swing_foot: np.ndarray  # (p2h, p2v)


class _Scalar:
    """A plant, a context of it and buffers: one RabbitModel's scratch of one kind and scalar type."""

    def __init__(self, plant: MultibodyPlant):
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self.world = plant.world_frame()
        self.torso = plant.GetBodyByName("torso").body_frame()
        self.stance_tibia = plant.GetBodyByName("stance_tibia").body_frame()
        self.swing_tibia = plant.GetBodyByName("swing_tibia").body_frame()
        self.origin = np.zeros((3, 1))
        # The foot: the tibia's lower end, in the tibia's frame (which sits at the knee).
        self.foot = (
            plant.GetFrameByName("stance_tibia_foot_frame").GetFixedPoseInBodyFrame().translation()[:, None]
        )
        self._rhs = {}
        # The hot path's (q, q') as bytes while the context holds it (None after any other setter), so
        # that the calls of one state share one plant update and the plant's own kinematics cache.
        self.key = None
        self.pv = None  # the plant positions and velocities at `key`
        # Buffers of the inverse dynamics.
        self.forces = (
            MultibodyForces if isinstance(plant, MultibodyPlant) else MultibodyForces_[AutoDiffXd]
        )(plant)
        self.zero_v = np.zeros(plant.num_velocities())

    def rhs(self, first_columns: np.ndarray, extra: int) -> np.ndarray:
        """A right-hand side buffer [first_columns, one free column, `extra` free columns], kept."""
        if extra not in self._rhs:
            buf = np.zeros((first_columns.shape[0], first_columns.shape[1] + 1 + extra), order="F")
            buf[:, : first_columns.shape[1]] = first_columns
            self._rhs[extra] = buf
        return self._rhs[extra]


class _Table:
    """`model._pinned[float]` / `[object]`: the model's scratch of one kind, by scalar type."""

    def __init__(self, model, kind: str):
        self._model, self._kind = model, kind

    def __getitem__(self, scalar) -> _Scalar:
        return self._model.scratch(self._kind, scalar)


class RabbitModel:
    """Single-support dynamics D q'' + C q' + G = B u (+ J_hip' F) and kinematics of RABBIT.

    Wraps a pinned single-support MultibodyPlant and the floating 7-DOF plant
    used for the impact, each in float and AutoDiffXd. The plants are built
    once and never change; each RabbitModel keeps its own scratch contexts, so
    one RabbitModel must not be used from two threads at once: `fork()` gives
    another with fresh contexts and the same plants (what each Drake Context of
    a simulated system holds, in a cache entry).
    """

    def __init__(self, params: RabbitParams | None = None):
        self.params = params if params is not None else RabbitParams.wgk2003()
        if not isinstance(self.params, RabbitParams):
            raise ValueError(f"params must be a RabbitParams, got {type(self.params).__name__}")
        pinned = build_rabbit_plant(self.params, floating=False)
        floating = build_rabbit_plant(self.params, floating=True)
        self._plants = {"pinned": {float: pinned}, "floating": {float: floating}}
        self.T = coordinate_map(pinned)
        self.T_floating = coordinate_map(floating)
        self._T2 = np.kron(np.eye(2), self.T)  # (q, q') -> plant positions and velocities
        self._T_inv = np.linalg.inv(self.T)
        self._T_inv_T_B = self._T_inv.T @ B  # joint torques as plant generalized forces
        self._scratch = {}
        self._hot = None  # scratch("pinned") for the hot path, once made
        self._parameter_gradients = {}  # name -> derivative vector (`with_parameter_gradients`)

    def fork(self) -> RabbitModel:
        """A RabbitModel on the same (immutable) plants with its own scratch contexts."""
        other = object.__new__(RabbitModel)
        other.__dict__.update(self.__dict__)
        other._scratch = {}
        other._hot = None
        return other

    def __deepcopy__(self, memo) -> RabbitModel:
        """A fork: the plants never change, so a copy shares them and gets scratch contexts of its own.

        Drake copies the cache values of a Context (a RabbitModel in each) when it allocates and clones
        Contexts; copying the plants too would cost a MultibodyPlant clone each time.
        """
        return self.fork()

    def with_parameter_gradients(self, gradients: Mapping[str, np.ndarray]) -> RabbitModel:
        """A fork of this model whose AutoDiffXd computations also differentiate with respect to the robot's
        parameters: parameter `name` (one of `params.MODEL_PARAMETERS`) is an AutoDiffXd with derivative
        vector gradients[name], in the plants' context parameters (the bodies' spatial inertias, the knee
        and foot frames' offsets) and the swing foot's point. All vectors have one length, that of the
        derivatives of the states and coefficients the model is called with. Float computations are the
        model's own.
        """
        unknown = sorted(set(gradients) - set(MODEL_PARAMETERS))
        if unknown:
            raise ValueError(f"unknown model parameters {unknown}; valid: {', '.join(MODEL_PARAMETERS)}")
        gradients = {name: np.asarray(g, dtype=float).reshape(-1) for name, g in gradients.items()}
        if len({g.size for g in gradients.values()}) > 1:
            raise ValueError("the parameters' derivative vectors must have one length")
        other = self.fork()
        other._parameter_gradients = gradients
        return other

    def _seed_parameters(self, s: _Scalar) -> None:
        """The parameters with their derivatives (`with_parameter_gradients`) into an AutoDiffXd scratch."""

        def seeded(name: str) -> AutoDiffXd:
            gradient = self._parameter_gradients.get(name)
            value = self.params.parameter_value(name)
            return AutoDiffXd(value) if gradient is None else AutoDiffXd(value, gradient)

        zero = AutoDiffXd(0.0)
        for name in ("stance_tibia", "stance_femur", "torso", "swing_femur", "swing_tibia"):
            kind = name.split("_")[-1]
            mass, inertia, com = (seeded(f"{kind}_{field}") for field in ("mass", "inertia", "com"))
            p_com = np.array([zero, zero, com if kind == "torso" else -com])
            s.plant.GetBodyByName(name).SetSpatialInertiaInBodyFrame(
                s.context,
                SpatialInertia_[AutoDiffXd].MakeFromCentralInertia(
                    mass, p_com, RotationalInertia_[AutoDiffXd](inertia, inertia, inertia)
                ),
            )
        length = seeded("leg_link_length")
        offset = RigidTransform_[AutoDiffXd](p=np.array([zero, zero, -length]))
        for frame in ("stance_femur_knee", "swing_femur_knee", "stance_tibia_foot_frame"):
            s.plant.GetFrameByName(frame).SetPoseInParentFrame(s.context, offset)
        s.foot = np.array([[zero], [zero], [-length]])

    def _plant(self, kind: str, scalar) -> MultibodyPlant:
        plants = self._plants[kind]
        if scalar not in plants:
            plants[scalar] = plants[float].ToAutoDiffXd()
        return plants[scalar]

    @property
    def _pinned(self):
        return _Table(self, "pinned")

    @property
    def _floating(self):
        return _Table(self, "floating")

    def scratch(self, kind: str, scalar=float) -> _Scalar:
        """This model's own plant and context of one kind ("pinned" or "floating") and scalar type."""
        key = (kind, scalar)
        if key not in self._scratch:
            s = _Scalar(self._plant(kind, scalar))
            if scalar is not float and self._parameter_gradients:
                self._seed_parameters(s)
            self._scratch[key] = s
        return self._scratch[key]

    # ----------------------------------------------------------------- helpers
    def _set(self, table, T, q, v=None) -> _Scalar:
        q = np.asarray(q)
        if q.dtype != object and (v is None or np.asarray(v).dtype != object):
            return self._set_float(table[float], T, q, v)
        s = table[object]
        s.key = None
        if q.shape != (T.shape[1],):
            raise ValueError(f"q must have shape ({T.shape[1]},), got {q.shape}")
        s.plant.SetPositions(s.context, as_autodiff(matmul(T, q)))
        if v is not None:
            v = np.asarray(v)
            if v.shape != (T.shape[1],):
                raise ValueError(f"v must have shape ({T.shape[1]},), got {v.shape}")
            s.plant.SetVelocities(s.context, as_autodiff(matmul(T, v)))
        return s

    @staticmethod
    def _set_float(s: _Scalar, T, q, v) -> _Scalar:
        s.key = None
        if q.shape != (T.shape[1],):
            raise ValueError(f"q must have shape ({T.shape[1]},), got {q.shape}")
        if v is None:
            s.plant.SetPositions(s.context, T @ q)
            return s
        v = np.asarray(v)
        if v.shape != (T.shape[1],):
            raise ValueError(f"v must have shape ({T.shape[1]},), got {v.shape}")
        s.plant.SetPositionsAndVelocities(s.context, np.concatenate([T @ q, T @ v]))
        return s

    def _pin(self, q, v=None) -> _Scalar:
        return self._set(self._pinned, self.T, q, v)

    def _point(self, s: _Scalar, frame, p) -> np.ndarray:
        return s.plant.CalcPointsPositions(s.context, frame, p, s.world)[[0, 2], 0]

    def _jacobian(self, s: _Scalar, frame, p, T) -> np.ndarray:
        J = s.plant.CalcJacobianTranslationalVelocity(
            s.context, JacobianWrtVariable.kV, frame, p, s.world, s.world
        )
        return matmul(J[[0, 2], :], T)

    # ---------------------------------------------------------------- dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """D(q), 5 x 5."""
        s = self._pin(q)
        return _congruence(self.T, s.plant.CalcMassMatrix(s.context))

    def bias(self, q, v) -> np.ndarray:
        """C(q, q') q'."""
        s = self._pin(q, v)
        return matmul(self.T.T, s.plant.CalcBiasTerm(s.context))

    def gravity(self, q) -> np.ndarray:
        """G(q) = dV/dq."""
        s = self._pin(q)
        return -matmul(self.T.T, s.plant.CalcGravityGeneralizedForces(s.context))

    def dynamics_terms(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        """D(q) and C(q, q') q' + G(q) from one plant update."""
        s = self._pin(q, v)
        plant, ctx = s.plant, s.context
        D = _congruence(self.T, plant.CalcMassMatrix(ctx))
        h = matmul(self.T.T, plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx))
        return D, h

    # ------------------------------------------------- the simulation's hot path
    # Float states x = (q, q') only, no validation, one plant update per call, and NaN (never an
    # exception) where the model is undefined, so an integrator's wild trial state makes it shrink
    # the step instead of aborting the run. ndarray.dot, not @: on these small arrays it costs
    # half as much (no generalized-ufunc dispatch).
    def _at(self, x: np.ndarray) -> _Scalar:
        """The float pinned scratch with its context at x = (q, q'), set only when x changed."""
        s = self._hot
        if s is None:
            s = self._hot = self.scratch("pinned")
        key = x.tobytes()
        if key != s.key:
            if not math.isfinite(x.dot(x)):
                # An integrator's wild trial state: MultibodyPlant would abort the process on it
                # (a failed DRAKE_DEMAND), so the callers answer NaN and the step is rejected. (One
                # dot product is the cheap test: NaN and infinity propagate, and a state too large
                # to square, beyond 1e154, is as wild.)
                return None
            pv = self._T2.dot(x)
            s.plant.SetPositionsAndVelocities(s.context, pv)
            s.key, s.pv = key, pv
        return s

    def support_solve(self, x: np.ndarray, hip_force: bool = False) -> np.ndarray:
        """D^-1 [B, C q' + G] (5 x 5) at x = (q, q'), with D^-1 J_hip' (5 x 2) appended if asked.

        One Cholesky solve in the plant's own coordinates: D = T' M T, so D^-1 T' = T^-1 M^-1; C q' + G
        is the inverse dynamics at zero acceleration with gravity applied (one call). For AutoDiffXd x
        (an object array) the same solve with derivatives (`autodiff.solve`), never NaN.
        """
        if x.dtype == object:
            return self._support_solve_autodiff(x, hip_force)
        s = self._at(x)
        if s is None:
            return np.full((NQ, NU + 1 + (2 if hip_force else 0)), np.nan)
        plant, ctx = s.plant, s.context
        rhs = s.rhs(self._T_inv_T_B, 2 if hip_force else 0)
        plant.CalcForceElementsContribution(ctx, s.forces)
        rhs[:, NU] = plant.CalcInverseDynamics(ctx, s.zero_v, s.forces)
        if hip_force:
            J = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, s.torso, s.origin, s.world, s.world
            )
            rhs[:, NU + 1 :] = J[0:3:2].T
        _, X, info = lapack.dposv(plant.CalcMassMatrix(ctx), rhs)
        return self._T_inv.dot(X) if info == 0 else np.full(rhs.shape, np.nan)

    def _support_solve_autodiff(self, x: np.ndarray, hip_force: bool) -> np.ndarray:
        s = self.scratch("pinned", object)
        s.key = None
        plant, ctx = s.plant, s.context
        plant.SetPositionsAndVelocities(ctx, matmul(self._T2, x))
        plant.CalcForceElementsContribution(ctx, s.forces)
        columns = [self._T_inv_T_B, plant.CalcInverseDynamics(ctx, s.zero_v, s.forces)[:, None]]
        if hip_force:
            J = plant.CalcJacobianTranslationalVelocity(
                ctx, JacobianWrtVariable.kV, s.torso, s.origin, s.world, s.world
            )
            columns.append(J[0:3:2].T)
        return autodiff.solve(plant.CalcMassMatrix(ctx), np.hstack(columns), left=self._T_inv)

    def walking_kinematics(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Swing foot (p2h, p2v) and its velocity, hip position and velocity at x = (q, q')."""
        s = self._at(x)
        if s is None:
            return (np.full(2, np.nan),) * 4
        plant, ctx, world = s.plant, s.context, s.world
        J2 = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, s.swing_tibia, s.foot, world, world
        )
        Jh = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, s.torso, s.origin, world, world
        )
        foot = plant.CalcPointsPositions(ctx, s.swing_tibia, s.foot, world)
        hip = plant.CalcPointsPositions(ctx, s.torso, s.origin, world)
        v = s.pv[NQ:]
        return foot[0:3:2, 0], J2[0:3:2].dot(v), hip[0:3:2, 0], Jh[0:3:2].dot(v)

    def swing_foot_acceleration(self, x: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The swing foot's acceleration J2 q'' + J2' q' at x = (q, q')."""
        s = self._at(x)
        if s is None:
            return np.full(2, np.nan)
        plant, ctx = s.plant, s.context
        J2 = plant.CalcJacobianTranslationalVelocity(
            ctx, JacobianWrtVariable.kV, s.swing_tibia, s.foot, s.world, s.world
        )
        bias = plant.CalcBiasTranslationalAcceleration(
            ctx, JacobianWrtVariable.kV, s.swing_tibia, s.foot, s.world, s.world
        )[:, 0]
        return (J2.dot(self.T.dot(qdd)) + bias)[0:3:2]

    def com_terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J_com, J_com' q') in (x, z) at x = (q, q'), J_com in the plant's velocities (a_com = J_com T
        q'' + J_com' q'). They depend on the state alone, so a stance force for new torques at the
        same state needs no plant call (`reaction`)."""
        s = self._at(x)
        if s is None:
            return np.full((2, self.T.shape[0]), np.nan), np.full(2, np.nan)
        plant, ctx = s.plant, s.context
        J = plant.CalcJacobianCenterOfMassTranslationalVelocity(ctx, JacobianWrtVariable.kV, s.world, s.world)
        bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(
            ctx, JacobianWrtVariable.kV, s.world, s.world
        )
        return J[0:3:2], bias[0:3:2]

    def reaction(self, com_terms: tuple[np.ndarray, np.ndarray], qdd: np.ndarray, hip_force=None):
        """(F_T, F_N) on the stance foot from `com_terms` at a state and the accelerations q'' there:
        Newton's law for the whole robot, F_ground = m a_com - m g - F_hip."""
        J, bias = com_terms
        m = self.params.total_mass
        F = m * (J.dot(self.T.dot(qdd)) + bias)
        F[1] += m * self.params.gravity
        if hip_force is not None:
            F -= hip_force
        return F

    def ground_reaction(self, x: np.ndarray, qdd: np.ndarray, hip_force=None) -> np.ndarray:
        """(F_T, F_N) on the stance foot at x = (q, q') with accelerations q'' (`reaction`)."""
        return self.reaction(self.com_terms(x), qdd, hip_force)

    def support_terms(self, q, v) -> SupportTerms:
        """D, C q', G, the CoM Jacobian and bias acceleration, and the swing-foot position."""
        s = self._pin(q, v)
        plant, ctx, world = s.plant, s.context, s.world
        T = self.T
        J_com = plant.CalcJacobianCenterOfMassTranslationalVelocity(ctx, JacobianWrtVariable.kV, world, world)
        a_com = plant.CalcBiasCenterOfMassTranslationalAcceleration(ctx, JacobianWrtVariable.kV, world, world)
        return SupportTerms(
            _congruence(T, plant.CalcMassMatrix(ctx)),
            matmul(T.T, plant.CalcBiasTerm(ctx)),
            -matmul(T.T, plant.CalcGravityGeneralizedForces(ctx)),
            matmul(J_com[[0, 2], :], T),
            a_com[[0, 2]],
            self._point(s, s.swing_tibia, s.foot),
        )

    def kinetic_energy(self, q, v):
        s = self._pin(q, v)
        return s.plant.CalcKineticEnergy(s.context)

    def potential_energy(self, q):
        s = self._pin(q)
        return s.plant.CalcPotentialEnergy(s.context)

    # -------------------------------------------------------------- kinematics
    def hip_position(self, q) -> np.ndarray:
        """(x, z) of the hip, stance foot at the origin."""
        s = self._pin(q)
        return self._point(s, s.torso, np.zeros(3))

    def hip_jacobian(self, q) -> np.ndarray:
        s = self._pin(q)
        return self._jacobian(s, s.torso, np.zeros(3), self.T)

    def swing_foot_position(self, q) -> np.ndarray:
        """(p2h, p2v) of the swing foot, stance foot at the origin."""
        s = self._pin(q)
        return self._point(s, s.swing_tibia, s.foot)

    def swing_foot_jacobian(self, q) -> np.ndarray:
        s = self._pin(q)
        return self._jacobian(s, s.swing_tibia, s.foot, self.T)

    def swing_foot_bias_acceleration(self, q, v) -> np.ndarray:
        """J2'(q, q') q', so that the swing foot's acceleration is J2 q'' + this."""
        s = self._pin(q, v)
        a = s.plant.CalcBiasTranslationalAcceleration(
            s.context, JacobianWrtVariable.kV, s.swing_tibia, s.foot, s.world, s.world
        )
        return a[[0, 2], 0]

    def com_position(self, q) -> np.ndarray:
        s = self._pin(q)
        return s.plant.CalcCenterOfMassPositionInWorld(s.context)[[0, 2]]

    def com_jacobian(self, q) -> np.ndarray:
        s = self._pin(q)
        J = s.plant.CalcJacobianCenterOfMassTranslationalVelocity(
            s.context, JacobianWrtVariable.kV, s.world, s.world
        )
        return matmul(J[[0, 2], :], self.T)

    def com_bias_acceleration(self, q, v) -> np.ndarray:
        """J_com'(q, q') q', so that the CoM acceleration is J_com q'' + this."""
        s = self._pin(q, v)
        a = s.plant.CalcBiasCenterOfMassTranslationalAcceleration(
            s.context, JacobianWrtVariable.kV, s.world, s.world
        )
        return a[[0, 2]]

    def angular_momentum_about(self, q, v, point) -> float:
        """Angular momentum (counter-clockwise positive) about a world point; stance foot at the origin."""
        s = self._pin(q, v)
        p = np.array([point[0], 0.0, point[1]])
        h = s.plant.CalcSpatialMomentumInWorldAboutPoint(s.context, p).rotational()
        return -h[1]  # the plane's counter-clockwise axis is -y

    # ----------------------------------------------------------------- floating
    def floating_terms(self, q, v=None) -> tuple[np.ndarray, np.ndarray]:
        """Mass matrix D_e (7 x 7) and swing-foot Jacobian E2 (2 x 7) in q_e = (q, x_foot, z_foot)."""
        ad = is_autodiff(q) or (v is not None and is_autodiff(v))
        zeros = np.zeros(2, dtype=object if ad else float)
        qe = np.concatenate([q, zeros])
        s = self._set(self._floating, self.T_floating, qe)
        De = _congruence(self.T_floating, s.plant.CalcMassMatrix(s.context))
        E2 = self._jacobian(s, s.swing_tibia, s.foot, self.T_floating)
        return De, E2

    def floating_positions(self, q, stance_foot=(0.0, 0.0)) -> np.ndarray:
        """Positions of the floating plant (for visualisation) with the stance foot at `stance_foot`."""
        qe = np.concatenate([np.asarray(q, dtype=float), np.asarray(stance_foot, dtype=float)])
        return self.T_floating @ qe
