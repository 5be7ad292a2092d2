"""The vertical hopper body: a MuJoCo model read from MJCF (ROS-free).

The MJCF (shipped: ``config/models/hopper.xml``) must name, as that file documents:
joint ``hop_z`` (vertical slide of the torso), joint ``leg`` (leg extension q, m),
tendon ``mtu`` (a fixed tendon across the leg), actuator ``muscle`` (a motor on that
tendon), geoms ``floor`` (on a mocap body, so its height can be stepped) and ``foot``,
and the custom numeric ``mtu_rest_length_m``.
A missing one raises :class:`BodyModelError` naming it (one line).

Units SI: m, m/s, N, s. The MTU length is ``mtu_rest_length_m + ten_length``; its
velocity is ``ten_velocity`` (positive = lengthening). A muscle tension F (N, pulling)
is applied as ``ctrl = -F`` on the motor (a positive motor force lengthens the tendon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.params import ParameterError

__all__ = ["BodyModelError", "BodyState", "Hopper", "default_model_path"]

MODEL_FILE_NAME = "hopper.xml"
REQUIRED = {"joint": ("hop_z", "leg"), "tendon": ("mtu",), "actuator": ("muscle",),
            "geom": ("floor", "foot"), "numeric": ("mtu_rest_length_m",)}


class BodyModelError(ParameterError):
    """The body model (MJCF) is unusable; the message names what is wrong."""


def default_model_path() -> Path:
    """The installed ``config/models/hopper.xml``."""
    from ..resources import models_dir

    return models_dir() / MODEL_FILE_NAME


@dataclass(frozen=True)
class BodyState:
    """The body after a physics step (SI units).

    Attributes:
        time_s: physics time, s.
        height_m: torso height above the world origin, m.
        velocity_m_per_s: torso vertical velocity, m/s (positive up).
        leg_extension_m: leg joint q, m.
        leg_velocity_m_per_s: dq/dt, m/s.
        foot_clearance_m: lowest point of the foot above the floor, m (<= 0 in contact).
        contact: the foot touches the floor.
        ground_force_N: normal contact force of the floor on the foot, N.
        ground_height_m: floor height, m.
        mtu_length_m: MTU length, m.
        mtu_velocity_m_per_s: MTU velocity, m/s (positive = lengthening).
    """

    time_s: float
    height_m: float
    velocity_m_per_s: float
    leg_extension_m: float
    leg_velocity_m_per_s: float
    foot_clearance_m: float
    contact: bool
    ground_force_N: float
    ground_height_m: float
    mtu_length_m: float
    mtu_velocity_m_per_s: float


class Hopper:
    """A MuJoCo vertical hopper.

    Args:
        model_path: MJCF file (default: the shipped hopper.xml).
        initial_height_m: torso height at the start, m (None: the MJCF's); the leg
            starts at q = 0 (MTU at its rest length), at rest.
        share_model_of: another Hopper whose ``MjModel`` this one uses (its own
            ``MjData``; nothing here writes to the model): the bodies of a batch
            (:mod:`.batch`) share one. ``model_path`` is then ignored.

    The physics step is MuJoCo's ``mj_step`` with the MJCF's timestep; the loop
    (:mod:`xbridge_ros.body.loop`) runs ``physics_substeps`` of them per loop step.
    """

    def __init__(self, model_path: str | Path | None = None,
                 initial_height_m: float | None = None, share_model_of: Hopper | None = None
                 ) -> None:
        import mujoco

        self._mj = mujoco
        if share_model_of is not None:  # the same MjModel, an MjData of its own
            path = share_model_of.path
            self.model = share_model_of.model
        else:
            path = Path(model_path) if model_path is not None else default_model_path()
            if not path.is_file():
                raise BodyModelError(f"body model {path} does not exist")
            try:
                self.model = mujoco.MjModel.from_xml_path(str(path))
            except Exception as exc:  # mujoco raises ValueError with the parser's message
                msg = " ".join(str(exc).split())
                raise BodyModelError(f"body model {path} is not valid MJCF: {msg}") from None
        self.path = path
        m = self.model
        kinds = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "tendon": mujoco.mjtObj.mjOBJ_TENDON,
                 "actuator": mujoco.mjtObj.mjOBJ_ACTUATOR, "geom": mujoco.mjtObj.mjOBJ_GEOM,
                 "numeric": mujoco.mjtObj.mjOBJ_NUMERIC}
        ids: dict[str, int] = {}
        for kind, names in REQUIRED.items():
            for name in names:
                i = mujoco.mj_name2id(m, kinds[kind], name)
                if i < 0:
                    raise BodyModelError(f"body model {path} has no {kind} named {name!r} "
                                         f"(needs joints hop_z, leg; tendon mtu; actuator "
                                         f"muscle; geoms floor, foot; numeric "
                                         f"mtu_rest_length_m)")
                ids[name] = i
        for j in ("hop_z", "leg"):
            if m.jnt_type[ids[j]] != mujoco.mjtJoint.mjJNT_SLIDE:
                raise BodyModelError(f"body model {path}: joint {j!r} must be a slide joint")
        if m.actuator_trntype[ids["muscle"]] != mujoco.mjtTrn.mjTRN_TENDON \
                or m.actuator_trnid[ids["muscle"], 0] != ids["mtu"]:
            raise BodyModelError(f"body model {path}: actuator 'muscle' must act on tendon "
                                 f"'mtu'")
        self._ids = ids
        self._qz = int(m.jnt_qposadr[ids["hop_z"]])
        self._vz = int(m.jnt_dofadr[ids["hop_z"]])
        self._ql = int(m.jnt_qposadr[ids["leg"]])
        self._vl = int(m.jnt_dofadr[ids["leg"]])
        self._torso = int(m.jnt_bodyid[ids["hop_z"]])
        self._foot_geom = ids["foot"]
        self._floor_geom = ids["floor"]
        self.mtu_rest_length_m = float(m.numeric_data[m.numeric_adr[ids["mtu_rest_length_m"]]])
        if not (math.isfinite(self.mtu_rest_length_m) and self.mtu_rest_length_m > 0):
            raise BodyModelError(f"body model {path}: mtu_rest_length_m="
                                 f"{self.mtu_rest_length_m!r} must be > 0 m")
        self._mocap = int(m.body_mocapid[m.geom_bodyid[self._floor_geom]])
        if self._mocap < 0:
            raise BodyModelError(f"body model {path}: geom 'floor' must sit on a mocap body "
                                 f"(<body mocap=\"true\">) so that its height can move")
        self.data = mujoco.MjData(m)
        self._views: tuple | None = None
        # step(forces=False) splits the first physics step (mj_step2 ... mj_step1): Euler
        self._split = int(m.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_EULER)
        self._initial_height_m = initial_height_m
        self._force = np.zeros(6)
        self.reset()

    # ------------------------------------------------------------- accessors
    @property
    def timestep_s(self) -> float:
        """MuJoCo's physics timestep, s."""
        return float(self.model.opt.timestep)

    @property
    def time_s(self) -> float:
        """Physics time, s."""
        return float(self.data.time)

    @property
    def mtu_length_m(self) -> float:
        """MTU length, m."""
        return self.mtu_rest_length_m + float(self.data.ten_length[self._ids["mtu"]])

    @property
    def mtu_velocity_m_per_s(self) -> float:
        """MTU velocity, m/s (positive = lengthening)."""
        return float(self.data.ten_velocity[self._ids["mtu"]])

    @property
    def ground_height_m(self) -> float:
        """Floor height, m (the height of its mocap body)."""
        return float(self.data.mocap_pos[self._mocap, 2])

    @property
    def total_mass_kg(self) -> float:
        """Mass of all bodies, kg."""
        return float(np.sum(self.model.body_mass))

    def set_ground_height(self, height_m: float) -> None:
        """Move the floor (its mocap body) to ``height_m`` (m), and update the contacts."""
        if not math.isfinite(height_m):
            raise ParameterError(f"ground height {height_m!r} must be finite")
        self.data.mocap_pos[self._mocap, 2] = float(height_m)
        self._mj.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------ state
    def reset(self, initial_height_m: float | None = None) -> None:
        """Back to the initial state: at rest, leg at q = 0, floor at its MJCF height.

        ``initial_height_m`` (m): the torso height for this reset only (None: the one
        given at construction)."""
        mj = self._mj
        mj.mj_resetData(self.model, self.data)
        z = self._initial_height_m if initial_height_m is None else initial_height_m
        if z is not None:
            if not math.isfinite(z):
                raise ParameterError(f"initial height {z!r} m must be finite")
            z0 = float(self.model.body_pos[self._torso, 2])
            self.data.qpos[self._qz] = float(z) - z0
        self.data.ctrl[:] = 0.0
        mj.mj_forward(self.model, self.data)

    def state(self) -> BodyState:
        """The present body state (after the last step)."""
        d, m = self.data, self.model
        ground = self.ground_height_m
        foot_z = float(d.geom_xpos[self._foot_geom, 2])
        radius = float(m.geom_size[self._foot_geom, 0])
        fn = 0.0
        contact = False
        for i in range(d.ncon):
            c = d.contact[i]
            if {int(c.geom1), int(c.geom2)} == {self._foot_geom, self._floor_geom}:
                self._mj.mj_contactForce(m, d, i, self._force)
                fn += float(self._force[0])
                contact = True
        return BodyState(time_s=float(d.time), height_m=float(d.xpos[self._torso, 2]),
                         velocity_m_per_s=float(d.qvel[self._vz]),
                         leg_extension_m=float(d.qpos[self._ql]),
                         leg_velocity_m_per_s=float(d.qvel[self._vl]),
                         foot_clearance_m=foot_z - radius - ground, contact=contact,
                         ground_force_N=fn, ground_height_m=ground,
                         mtu_length_m=self.mtu_length_m,
                         mtu_velocity_m_per_s=self.mtu_velocity_m_per_s)

    def readings(self, ground_force: bool = True) -> tuple:
        """The fields of :meth:`state` as a plain tuple, in its order (the same numbers,
        without building the dataclass; for the batched loop, :mod:`.batch`).

        ``ground_force=False`` skips the contact-force evaluation (``mj_contactForce``)
        and gives ``ground_force_N`` as NaN; everything else is unchanged.
        """
        v = self._views
        if v is None:
            v = self._views = self._make_views()
        mocap_pos, geom_xpos, xpos, qpos, qvel, ten_length, ten_velocity = v
        d = self.data
        ground = float(mocap_pos[self._mocap, 2])
        foot_z = float(geom_xpos[self._foot_geom, 2])
        fn = 0.0 if ground_force else math.nan
        contact = False
        ncon = d.ncon
        if ncon:
            con = d.contact
            g1, g2 = con.geom1.tolist(), con.geom2.tolist()
            foot, floor = self._foot_geom, self._floor_geom
            for i in range(ncon):
                a, b = g1[i], g2[i]
                if (a == foot and b == floor) or (a == floor and b == foot):
                    contact = True
                    if ground_force:
                        self._mj.mj_contactForce(self.model, d, i, self._force)
                        fn += float(self._force[0])
        mtu = self._ids["mtu"]
        return (float(d.time), float(xpos[self._torso, 2]), float(qvel[self._vz]),
                float(qpos[self._ql]), float(qvel[self._vl]),
                foot_z - self._foot_radius - ground, contact, fn, ground,
                self.mtu_rest_length_m + float(ten_length[mtu]), float(ten_velocity[mtu]))

    def _make_views(self) -> tuple:
        """The MjData arrays readings() reads (views: MuJoCo keeps their memory)."""
        d = self.data
        self._foot_radius = float(self.model.geom_size[self._foot_geom, 0])
        return (d.mocap_pos, d.geom_xpos, d.xpos, d.qpos, d.qvel, d.ten_length,
                d.ten_velocity)

    def step(self, muscle_force_N: float, n_substeps: int = 1, forces: bool = True) -> None:
        """Apply the muscle tension (N) and advance ``n_substeps`` physics steps.

        Afterwards the derived quantities (positions of bodies, tendon length, contacts)
        are recomputed for the new state (``mj_forward``): ``mj_step`` leaves those of the
        state it started from. ``forces=False`` computes only the position and velocity
        stages of the new state (positions, tendon length and velocity, contacts; not the
        accelerations and contact forces: :meth:`state`'s ``ground_force_N`` is then not
        the new state's; :meth:`readings` without the ground force), and reuses them for the
        next step: the first physics step is ``mj_step2`` (the stages ``mj_step1`` left, or
        ``mj_forward`` after a reset or a floor move), then ``mj_step`` for the others,
        then ``mj_step1`` for the new state. The motion is the same bit for bit
        (``mj_forward`` changes none of the state, and with the Euler integrator
        ``mj_step1`` + ``mj_step2`` is ``mj_step``; tests/test_batch_hopper.py). With
        another integrator than Euler: ``mj_step``, then the two stages.
        """
        F = float(muscle_force_N)
        if not math.isfinite(F):
            raise ParameterError(f"muscle force {muscle_force_N!r} N is not finite")
        m, d, mj = self.model, self.data, self._mj
        d.ctrl[self._ids["muscle"]] = -F
        n = int(n_substeps)
        if forces:
            if n > 0:  # mj_step repeated n times in C (nstep), as n calls
                mj.mj_step(m, d, n)
            mj.mj_forward(m, d)
        elif n > 0 and self._split:
            # the first step's position and velocity stages are those every method here
            # leaves computed for the present state (mj_forward, or mj_step1 below): its
            # second half (mj_step2) completes it as mj_step would (Euler: mj_step1 +
            # mj_step2 is mj_step); mj_step1 then computes the new state's stages
            mj.mj_step2(m, d)
            if n > 1:
                mj.mj_step(m, d, n - 1)
            mj.mj_step1(m, d)
        else:
            if n > 0:
                mj.mj_step(m, d, n)
            mj.mj_fwdPosition(m, d)
            mj.mj_fwdVelocity(m, d)
