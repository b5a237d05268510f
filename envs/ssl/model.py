"""MJCF model of an SSL Division B field, generated from parameters.

``build_mjcf(num_robots, ...)`` returns the XML of a field with
``num_robots`` robots (only the robots on the field are simulated; see
``env.py`` for padding) and the ball. Dimensions come from ``FieldGeometry``
(SSL Division B: 9 x 6 m playing area, 0.3 m run-off to the walls, goals 1.0
m wide and 0.18 m deep with 0.02 m walls, defense areas 1 x 2 m, centre
circle 1 m across; robots 0.18 m across, 0.15 m high, 2.5 kg; ball 0.043 m,
0.046 kg). Field markings are not in the model: they are rules (``env.py``)
and drawings (``render.py``).

Model
-----
* Planar bodies. Each robot has slide-x, slide-y and hinge-z joints, the ball
  slide-x and slide-y joints; gravity, limits, equality, friction loss,
  springs, dampers and actuation are disabled (forces come in through
  ``qfrc_applied``). Nothing touches the floor, so there is no floor geom.
  The planar ball cannot fly or spin: cheaper, and chip kicks are not in the
  action space (TRAPS's future work).
* Every collision shape is centred at the ball's height (z = 0.0215 m), so
  contact normals are horizontal and sphere, capsule and cylinder robots all
  present the same 0.09 m circle to the ball and to each other.
* Contact filtering (contype / conaffinity bits: robot 1, ball 2, goal 4):
  robot-robot and robot-ball contacts, ball-goal-wall contacts (3 horizontal
  capsules per goal: two sides and the back, capsules because MJX has cheap
  sphere-capsule and capsule-capsule functions and refuses cylinder-box).
  Robots against walls and goals are handled kinematically in ``env.py``;
  the ball needs no field walls because leaving the field ends the episode.
  Contacts are frictionless (condim 1: one constraint row each), for 15 + 6 +
  6 = 27 candidate contacts in 3v3.
* Solver: Newton, 2 iterations, 4 line-search iterations, Euler integrator,
  timestep 0.01 s, 5 sub-steps per 0.05 s control step; sparse Jacobians on
  the CPU (dense ones deadlock ``jit(vmap(mjx.step))`` on 2 cores with
  mujoco-mjx 3.17).

Measurements (2026-12-14)
-------------------------
``envs.ssl.bench.compare_configs`` (random actions, auto-reset,
``jit(vmap(step))`` in ``lax.scan``), ``ssl_3v3`` unless noted, on the
2-core shared CPU ("Intel Xeon Processor", jax 0.10.2, mujoco-mjx 3.17.0,
jacobian sparse) while other workers loaded it (load average 4-7): absolute
figures drift by up to 2x between runs, so each comparison below was timed
round-robin in one process, best of 3 rounds; (d) marks the defaults.
Env steps/s count control steps summed over fields; physics steps/s are
that times the sub-steps.

=========================  ======  =====  ===========  ==========
configuration              envs    steps  env steps/s  compile s
=========================  ======  =====  ===========  ==========
sphere robots (d)          1024    10     6,510        26
capsule robots             1024    10     5,935        16
cylinder robots            1024    10     642          34
sphere robots              256     20     4,662        27
capsule robots             256     20     5,248        18
cylinder robots            256     20     595          46
Newton 1 iter / ls 2       256     20     8,048        29
Newton 2 iter / ls 4 (d)   256     20     6,602        26
Newton 4 iter / ls 6       256     20     6,103        36
5 x 0.01 s sub-steps (d)   256     20     4,407        20
10 x 0.005 s sub-steps     256     20     2,506        16
4 x 0.0125 s sub-steps     256     20     6,397        28
ssl_1v1                    256     20     20,036       22
ssl_2v2                    256     20     11,332       27
ssl_3v3                    256     20     6,308        13
=========================  ======  =====  ===========  ==========

Why the defaults won:

* Sphere robots: as fast as capsules (within the run-to-run noise: faster at
  1024 envs, slower at 256) and about 10x faster than cylinders, whose
  sphere-cylinder and cylinder-cylinder contacts go through MJX's SDF
  solver. With shapes centred at the ball's height all three give the same
  footprint, so sphere (the simplest analytic pair) is the default and the
  others remain selectable (``robot_shape``).
* Solver: 1 Newton iteration is ~20% faster but inaccurate: 64 3v3 fields
  of robots driving into each other for 60 steps reached 32 mm robot-robot
  penetration with 1 iteration against 18.7 mm with 2 or 8, and positions
  after 20 steps differed from 8 iterations by 63 mm (1 iteration) against
  1 mm (2 iterations). 4 iterations buy nothing over 2.
* Sub-steps: cost is linear in sub-steps (about 25k physics steps/s at 256
  envs whatever the timestep). 0.01 s is the largest step that keeps
  MuJoCo's default contact time constant (0.02 s >= 2 timesteps) and moves a
  6.5 m/s ball 65 mm per step, less than the 111.5 mm robot-ball contact
  distance, so kicked balls bounce off robots instead of tunnelling (tested);
  0.0125 s is 45% faster but moves the ball 81 mm per step and softens
  contacts. Goals and balls out are checked after every sub-step.
* Planar robots and ball with 27 frictionless candidate contacts keep the
  constraint system small (nv = 20 in 3v3). Free bodies on a floor (not
  measured here) would add a floor contact per body and 3 more DOFs each.
"""

from __future__ import annotations

import dataclasses


ROBOT_SHAPES = ("sphere", "capsule", "cylinder")
IMPLS = ("jax", "warp")
JACOBIANS = ("auto", "sparse", "dense")


@dataclasses.dataclass(frozen=True)
class FieldGeometry:
    """SSL Division B dimensions (metres); the field's centre is the origin, blue defends -x."""

    half_length: float = 4.5  # playing area 9 m long
    half_width: float = 3.0  # playing area 6 m wide
    boundary: float = 0.3  # run-off between the field lines and the walls
    goal_half_width: float = 0.5  # goal mouth 1.0 m wide (inner)
    goal_depth: float = 0.18  # inner depth
    goal_wall: float = 0.02  # goal wall thickness
    defense_depth: float = 1.0  # defense area 1 m deep (along x)
    defense_half_width: float = 1.0  # defense area 2 m wide (along y)
    center_circle_radius: float = 0.5  # 1 m diameter
    robot_radius: float = 0.09  # robots fit a 0.18 m diameter cylinder
    robot_height: float = 0.15
    robot_mass: float = 2.5  # kg (SSL robots weigh 2.3-2.8 kg)
    ball_radius: float = 0.0215  # 0.043 m diameter
    ball_mass: float = 0.046  # kg

    @property
    def wall_x(self) -> float:
        return self.half_length + self.boundary

    @property
    def wall_y(self) -> float:
        return self.half_width + self.boundary

    @property
    def robot_inertia_z(self) -> float:
        # A solid cylinder: I = m r^2 / 2.
        return 0.5 * self.robot_mass * self.robot_radius**2


def build_mjcf(
    num_robots: int,
    field: FieldGeometry = FieldGeometry(),
    robot_shape: str = "sphere",
    timestep: float = 0.01,
    iterations: int = 2,
    ls_iterations: int = 4,
    solver: str = "Newton",
    jacobian: str = "sparse",
) -> str:
    """The field's MJCF: ``num_robots`` planar robots, a planar ball and the goals' walls."""
    if robot_shape not in ROBOT_SHAPES:
        raise ValueError(f"robot_shape={robot_shape!r} is not valid; choose one of {ROBOT_SHAPES}")
    if jacobian not in ("sparse", "dense"):
        raise ValueError(f"jacobian={jacobian!r} is not valid here; choose 'sparse' or 'dense'")
    f = field
    zb = f.ball_radius  # every collision shape is centred at the ball's height
    r = f.robot_radius
    inertia = f.robot_inertia_z
    # Collision bits: 1 = robot, 2 = ball, 4 = goal wall.
    # robot: contype 1, conaffinity 1|2  -> robot-robot, robot-ball
    # ball:  contype 2, conaffinity 4    -> ball-goal (ball-robot comes from the robot's affinity)
    # goal:  contype 4, conaffinity 0
    if robot_shape == "sphere":
        robot_geom = f'type="sphere" size="{r}"'
    elif robot_shape == "capsule":
        robot_geom = f'type="capsule" size="{r} {0.5 * f.robot_height - r if f.robot_height > 2 * r else 0.01}"'
    else:
        robot_geom = f'type="cylinder" size="{r} {0.5 * f.robot_height}"'
    robots = []
    for i in range(num_robots):
        robots.append(
            f"""
    <body name="robot_{i}" pos="0 0 {zb}">
      <joint name="robot_{i}_x" type="slide" axis="1 0 0"/>
      <joint name="robot_{i}_y" type="slide" axis="0 1 0"/>
      <joint name="robot_{i}_yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{f.robot_mass}" diaginertia="{inertia} {inertia} {inertia}"/>
      <geom name="robot_{i}_col" {robot_geom} contype="1" conaffinity="3" condim="1" rgba="0.2 0.2 0.9 1"/>
    </body>"""
        )
    # Goal walls: horizontal capsules at the ball's height (two sides and the back of each goal).
    goals = []
    gw, gd, t = f.goal_half_width, f.goal_depth, f.goal_wall
    for side, name in ((1, "yellow"), (-1, "blue")):
        x0, x1 = side * f.half_length, side * (f.half_length + gd + 0.5 * t)
        yw = gw + 0.5 * t
        segments = {
            "left": (x0, yw, x1, yw),
            "right": (x0, -yw, x1, -yw),
            "back": (x1, -yw, x1, yw),
        }
        for part, (ax, ay, bx, by) in segments.items():
            goals.append(
                f'    <geom name="goal_{name}_{part}" type="capsule" size="{0.5 * t}" '
                f'fromto="{ax} {ay} {zb} {bx} {by} {zb}" contype="4" conaffinity="0" condim="1"/>'
            )
    flags = 'gravity="disable" limit="disable" equality="disable" frictionloss="disable" ' \
        'spring="disable" damper="disable" actuation="disable" clampctrl="disable"'
    return f"""<mujoco model="ssl_division_b">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" iterations="{iterations}" ls_iterations="{ls_iterations}" solver="{solver}"
          jacobian="{jacobian}" integrator="Euler" cone="pyramidal">
    <flag {flags}/>
  </option>
  <worldbody>
{chr(10).join(goals)}
{''.join(robots)}
    <body name="ball" pos="0 0 {zb}">
      <joint name="ball_x" type="slide" axis="1 0 0"/>
      <joint name="ball_y" type="slide" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="{f.ball_mass}" diaginertia="1e-5 1e-5 1e-5"/>
      <geom name="ball_col" type="sphere" size="{f.ball_radius}" contype="2" conaffinity="4" condim="1"
            rgba="1 0.5 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""
