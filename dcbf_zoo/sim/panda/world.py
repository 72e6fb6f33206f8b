"""`PandaWorld`: the clutter world with the Panda's tool tip as the end effector.

The same interface as `ClutterWorld` (reset at a start, step by a planar action clipped to
`max_step`, the bottles' states, the full state saved and restored), so episodes, hold rollouts,
the physics oracle and the filters run on it unchanged. A step:

1. the commanded tip moves by the clipped action (from where it was commanded, not from where
   the tip lags: the arm catches up instead of falling further behind);
2. mink's IK turns the commanded tip into joint targets one control period ahead;
3. over the period's substeps the joint set-points go from the last targets to the new ones,
   their velocity ramping from the last step's to the new one over the first half of the period
   (`set_points`), and each actuator (the wheel's position servos, and the rail's) is given its
   set-point plus a feed-forward, divided by its gain, of the inertial, gravity, Coriolis and
   joint-damping torques of that motion and of half the last substep's contact torques (which a
   Panda's joint torque sensors measure; `CONTACT_FEEDFORWARD`): computed torque through position
   actuators, the model itself untouched. The feed-forward is set between `mj_step1` and
   `mj_step2`, from this substep's bias torques and mass matrix and the contact torques kept in
   `userdata`, so that it depends on the integration state alone and a restored state replays
   bit for bit.

The robot reports the achieved tip. Each step also records whether any arm geom other than the
tool touched a bottle in any substep (`last_arm_contact`) and the distance between the commanded
and the achieved tip after the step (`last_tracking_error`).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.panda.ik import TipIK
from dcbf_zoo.sim.panda.model import ARM_ROOT, FINGER_JOINTS, ROBOT_JOINTS, TOOL_GEOMS, TOOL_TIP, panda_scene_spec
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.world import STATE_SPEC, ClutterWorld, clip_action

CONTACT_FEEDFORWARD = 0.5
"""Share of the last substep's contact torques the servos compensate. 1 makes the arm stiff against
what it pushes: its tip then stays within 0.5 mm of the command, but it pushes harder than the mocap
sphere the zoo's barriers learned from (which sinks ~10 mm into a bottle it slides at full speed;
a 2 cm push at 12 cm tilts a bottle 10 deg under the sphere, 21-39 deg under the stiff arm), and
behind the recommended barrier 69 of 80 validation tasks (seeds 20000-20019 at 4/10/20/40 bottles)
ended safe at the goal against the sphere's 79. 0 leaves the servos' own compliance: 79/80, but a
median tracking error of 6.4 mm at 40 bottles. 0.5, chosen on those tasks: 79/80, 2.2 mm."""
RAMP_FRACTION = 0.5
"""The set-point velocity changes over this first part of each control step (half of 40 ms: 20 ms).
Chosen on the validation tasks 20000-20004 at 10 and 40 bottles, Do Nothing behind the recommended
barrier, while the servos still fed forward all the contact torques: the filter's f(r, u) = r + u
then missed the achieved tip by a median of 0.05 mm, 1.0 mm at the 95th percentile at 40 bottles
(linear moves: 0.6 and 8.9 mm; a quarter of the step: 2.4 mm at the 95th percentile; three
quarters: 3.2 mm). As shipped, with half of them: `benchmarks/rates.py panda-vs-sphere`, section 2."""


def _subtree_bodies(model: mujoco.MjModel, root: int) -> np.ndarray:
    """Ids of `root` and every body below it."""
    inside = np.zeros(model.nbody, dtype=bool)
    inside[root] = True
    for body in range(root + 1, model.nbody):  # parents come before their children
        inside[body] = inside[model.body_parentid[body]]
    return np.flatnonzero(inside)


class PandaWorld(ClutterWorld):
    """A MuJoCo clutter scene of `spec`'s bottles with the Panda on its gantry pushing them."""

    robot = "panda"

    def __init__(self, spec: SceneSpec, config: SceneConfig) -> None:
        if spec.heading:  # the rail, the IK's home posture and the carriage's set-points are along x
            raise ValueError(
                f"robot panda: its gantry runs along x, so it cannot push a task turned to heading "
                f"{math.degrees(spec.heading):.4g} deg; use robot sphere for turned tasks, or heading 0"
            )
        self.spec = spec
        self.config = config
        self.model = panda_scene_spec(spec, config).compile()
        self.data = mujoco.MjData(self.model)
        self._initial_qpos = self.model.qpos0.copy()
        n = spec.n_objects
        self._qpos_bottles = self.data.qpos[: 7 * n].reshape(n, 7)
        self._state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.ik = TipIK(config, float(np.max(spec.height, initial=config.bottle_height)))
        self._locate(n)
        self.last_arm_contact = False
        self.last_tracking_error = 0.0
        self.ramp_substeps = int(round(RAMP_FRACTION * config.substeps))
        self.contact_feedforward = CONTACT_FEEDFORWARD

    def _locate(self, n: int) -> None:
        model = self.model
        joints = [model.joint(name) for name in ROBOT_JOINTS]
        self._qadr = np.array([j.qposadr[0] for j in joints])
        self._dadr = np.array([j.dofadr[0] for j in joints])
        actuator_of = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)}
        self._act = np.array([actuator_of[j.id] for j in joints])
        self._fingers = np.array([actuator_of[model.joint(name).id] for name in FINGER_JOINTS])
        self._kp = model.actuator_gainprm[self._act, 0].copy()
        self._damping = model.dof_damping[self._dadr].copy()
        self._tip = model.site(TOOL_TIP).id
        k = len(ROBOT_JOINTS)
        # userdata: [set-point velocity at the step's end (k), joint targets at its end (k), commanded tip (2), contact torques (k)]
        self._vel, self._to, self._cmd = slice(0, k), slice(k, 2 * k), slice(2 * k, 2 * k + 2)
        self._acc, self._inertial = np.zeros(model.nv), np.zeros(model.nv)
        self._contact = slice(2 * k + 2, 3 * k + 2)
        arm = np.isin(model.geom_bodyid, _subtree_bodies(model, model.body(ARM_ROOT).id))
        arm[[model.geom(name).id for name in TOOL_GEOMS]] = False
        self._is_arm = arm & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))
        bottle_bodies = [model.body(f"bottle_{i}").id for i in range(n)]
        self._is_object = np.isin(model.geom_bodyid, bottle_bodies)

    # -- physics accessors --------------------------------------------------------------

    @property
    def robot_xy(self) -> np.ndarray:
        """(2,) the tool tip's achieved planar position (a copy)."""
        return self.data.site_xpos[self._tip, :2].copy()

    @property
    def commanded_xy(self) -> np.ndarray:
        """(2,) where the tip is commanded to be at the end of the current step."""
        return self.data.userdata[self._cmd].copy()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (8,) of the rail and joints 1-7 (m, rad, m/s, rad/s)."""
        return self.data.qpos[self._qadr].copy(), self.data.qvel[self._dadr].copy()

    def arm_touches_object(self) -> bool:
        """Whether a contact between an arm geom (not the tool) and a bottle is active now."""
        geoms = self.data.contact.geom[: self.data.ncon]
        a, b = geoms[:, 0], geoms[:, 1]
        return bool(np.any((self._is_arm[a] & self._is_object[b]) | (self._is_arm[b] & self._is_object[a])))

    # -- episode control ---------------------------------------------------------------

    def reset(self, robot_xy: np.ndarray) -> None:
        """Bottles upright at their spec positions, the arm solved to put its tip at `robot_xy`, then
        `settle_steps` MuJoCo steps of the bottles settling with the arm holding still."""
        robot_xy = np.asarray(robot_xy, dtype=np.float64)
        if robot_xy.shape != (2,) or not np.all(np.isfinite(robot_xy)):
            raise ValueError(f"robot_xy={robot_xy!r}: expected a finite (2,) position")
        model, data = self.model, self.data
        mujoco.mj_resetData(model, data)
        data.qpos[:] = self._initial_qpos
        q = self.ik.start(robot_xy)
        data.qpos[self._qadr] = q
        data.userdata[self._to] = q
        data.ctrl[self._fingers] = 0.0
        mujoco.mj_forward(model, data)
        data.userdata[self._cmd] = self.robot_xy
        for _ in range(self.config.settle_steps):
            self._substep(q, np.zeros_like(q))
        data.userdata[self._vel] = 0.0
        mujoco.mj_kinematics(model, data)  # positions (the tip's, the bottles' bodies') where the settling left them
        data.time = 0.0
        self.last_arm_contact = False
        self.last_tracking_error = float(np.linalg.norm(self.robot_xy - self.commanded_xy))

    def _substep(self, q_des: np.ndarray, qd_des: np.ndarray, qdd_des: np.ndarray | None = None) -> None:
        """One MuJoCo step towards set-points `q_des` moving at `qd_des`, accelerating at `qdd_des`:
        kp (ctrl - q) then supplies the inertial, bias, damping and contact torques on top of the
        set-point's pull."""
        model, data = self.model, self.data
        mujoco.mj_step1(model, data)  # positions, velocities, the mass matrix, this state's bias torques
        feedforward = data.qfrc_bias[self._dadr] + self._damping * qd_des
        if self.contact_feedforward:
            feedforward -= self.contact_feedforward * data.userdata[self._contact]
        if qdd_des is not None and qdd_des.any():
            self._acc[self._dadr] = qdd_des
            mujoco.mj_mulM(model, data, self._inertial, self._acc)
            feedforward += self._inertial[self._dadr]
        data.ctrl[self._act] = q_des + feedforward / self._kp
        mujoco.mj_step2(model, data)
        data.userdata[self._contact] = data.qfrc_constraint[self._dadr]

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply one planar waypoint displacement (clipped to `max_step`) to the commanded tip and
        return the applied one. Raises ActionError, before touching the simulator, on a bad action."""
        u = clip_action(action, self.config.max_step)
        data, model = self.data, self.model
        command = data.userdata[self._cmd] + u
        start = data.userdata[self._to].copy()
        target = self.ik.solve(start, command, self.config.control_period)
        data.userdata[self._to] = target
        data.userdata[self._cmd] = command
        touched = False
        for q, qd, qdd in set_points(start, target, data.userdata[self._vel].copy(), self.config, self.ramp_substeps):
            self._substep(q, qd, qdd)
            touched = touched or self.arm_touches_object()
        data.userdata[self._vel] = qd
        mujoco.mj_kinematics(model, data)  # the tip where the last substep left it
        self.last_arm_contact = touched
        self.last_tracking_error = float(np.linalg.norm(self.robot_xy - command))
        return u


def set_points(start: np.ndarray, target: np.ndarray, velocity: np.ndarray, config: SceneConfig, ramp: int):
    """The joint set-points (q, qd, qdd) at the end of each substep of a control step from `start` to
    `target` (each (8,)), entered at `velocity` (8,), the set-point velocity the last step left.

    The velocity ramps linearly from `velocity` to a cruise velocity over the first `ramp` substeps
    and cruises after; the cruise velocity is the one that ends the step exactly at `target`. A
    change of direction (the filter's detours) is then a bounded acceleration the servos are fed
    forward, not a jump in velocity they could only follow with a lag. ramp=0: a linear move."""
    h, n = config.timestep, config.substeps
    period = h * n
    if ramp <= 0:
        cruise = (target - start) / period
        for k in range(1, n + 1):
            yield start + (k / n) * (target - start), cruise, np.zeros_like(start)
        return
    ramp = min(ramp, n)
    tau = ramp * h
    cruise = (target - start - velocity * tau / 2) / (period - tau / 2)
    accel = (cruise - velocity) / tau
    for k in range(1, n + 1):
        t = k * h
        if k <= ramp:
            yield start + velocity * t + accel * t * t / 2, velocity + accel * t, accel
        else:
            yield start + (velocity + cruise) * tau / 2 + cruise * (t - tau), cruise, np.zeros_like(start)
