# GraspEnv settings (hrl_mjx/envs/grasp.py: GraspConfig holds the same defaults).
episode_length: 500       # control steps per episode (paper: 500)
ctrl_dt: 0.02             # seconds per control step
sim_dt: 0.005             # MuJoCo timestep (ctrl_dt / sim_dt substeps per control step)
solver: newton            # constraint solver: newton | cg (replaces arm_claw.xml's <option>; speed levers: benchmarks/levers.py)
solver_iterations: 5      # at most this many solver iterations per physics step
ls_iterations: 8          # at most this many line-search iterations per solver iteration
physics_precision: default # matmul precision of the physics: default (JAX's: TF32 on NVIDIA cards since Ampere) | high | highest (full float32, as on a CPU); the networks keep JAX's default
finger_damping: 1.0       # damping of the claw's slide joints, N s/m (arm_claw.xml: 1); higher closes slower and sinks the pads less into the object
object_x: [0.25, 0.42]    # object centre region (metres from the arm base)
object_y: [-0.15, 0.15]
object_yaw_noise: 0.0     # random yaw (radians) on top of the box facing the arm base
min_start_dist: 0.12      # minimum d(H, C) at reset (paper 5.1)
home_hand: [0.22, 0.0, 0.14]  # hand position of the home pose
home_noise: 0.05          # uniform noise (radians) on each arm joint at reset
near_start: 0.0           # share of training episodes that start with the open claw above the object (0: the paper's home starts; 1: Klimek's gripper skill)
near_height: 0.06         # ... the hand this far above the object's centre (metres)
near_noise: 0.02          # ... each coordinate moved by up to this much (metres)
held_start: 0.0           # beyond the paper: share of training episodes that start with the object held between the closed pads (a reverse curriculum for the lift); near_start + held_start <= 1
held_height: 0.05         # ... the object lifted uniformly between 1 cm and this much above its rest (metres)
obs_contact: false        # beyond the paper: the observation also holds each pad's contact with the object (two 0/1 flags)
c1: -1.0                  # eq. 16 weight of d(H, C); must be < 0
c2: 1.0                   # eq. 16 bonus for d(H, C) < reach_eps; must be > 0
c3: -2.0                  # eq. 16 weight of d(FT1, FT2); must be < 0
reach_eps: 0.02           # eps of eq. 16 and of the `reached` metric (metres)
lift_height: 0.05         # `lifted`/`success`: object this far above its rest height while grasped
w_reach: 1.0              # task reward: weight of 1 - tanh(reach_scale d(H, C))
w_grasp: 1.0              # task reward: weight of `grasped` (both pads touch the object)
w_lift: 2.0               # task reward: weight of grasped * min(lift / lift_height, 1)
reach_scale: 10.0         # task reward: sharpness of the reach term (1/metres)
grip_grasp: 0.0           # beyond the paper: + grip_grasp * grasped in r_gripper (0: eq. 16 as written)
grip_lift: 0.0            # beyond the paper: + grip_lift * grasped * min(lift / lift_height, 1) in r_gripper
action_mode: joint        # joint: 4 absolute joint targets + claw (the paper's arm) | cartesian: hand moves of up to hand_step per step + claw
hand_step: 0.01           # cartesian only: metres per control step of a full action
move_cost: 0.0            # cartesian only, beyond the paper: r_reacher, r_gripper and the task reward each pay move_cost * |xyz move|^2 per step (a push into the table then costs something)
wall_cost: 0.0            # cartesian only, beyond the paper: the same for the part of the move that the workspace clips away (in hand_steps): free moves cost nothing
reach_shape: linear       # beyond the paper: linear (d(H, C) in eq. 15/16 as written) | tanh (tanh(reach_scale d) - 1: steep near the object, 0 far away)
grip_close_radius: 0.0    # beyond the paper: > 0: eq. 16 claw term becomes c3 (d(FT1,FT2) - open width) within this d(H, C), 0 farther; 0: as written
