# Trajectory optimiser (TEB substitute) — jaxfollow.follow.planner.PlannerParams.
# Load with jaxfollow.follow.planner.load_planner_params("configs/planner.yaml").
# Weights multiply squared residuals (TEB's g2o convention). TEB settings of the
# published LBGP code (follow-notes.md): ref dt 0.3 s, 1.0 m/s, 2.1 rad/s, acc 2 / 2,
# min obstacle dist 0.35 m, dynamic inflation 0.55 m, kinematics 1000, forward 3000,
# time 100, obstacle 150, dynamic obstacle 800, velocity 19 / 5, acceleration 100 / 1.
# Here the limits are those of the faster default robot (RobotParams: 2.0 m/s) and the
# clearances are centre-to-centre and wider for it.
planner:
  # limits (match jaxfollow.follow.world.robot.RobotParams defaults)
  max_v: 2.0            # m/s
  min_v: -0.5           # m/s (reverse)
  max_w: 2.0            # rad/s
  max_acc: 2.0          # m/s^2
  max_ang_acc: 3.0      # rad/s^2
  penalty_eps: 0.05     # margin inside the limits (fraction)
  # band timing
  ref_dt: 0.3           # s (TEB dt_ref; also the person_pred sample interval)
  min_dt: 0.02          # s
  max_dt: 2.0           # s
  # person clearance, centre to centre (0.35 m footprint clearance + radii + speed margin)
  min_person_dist: 0.8  # m
  inflation_dist: 1.2   # m
  # weights
  w_kinematics: 1000.0
  w_forward: 100.0      # TEB 3000 forbids the reverse the faster robot may use
  w_time: 100.0
  w_v: 19.0
  w_w: 5.0
  w_acc: 100.0
  w_ang_acc: 1.0
  w_person: 800.0              # dynamic obstacle (predicted person)
  w_person_inflation: 20.0
  w_person_now: 400.0          # obstacle (person where they are now; TEB 150)
  w_person_now_inflation: 5.0
  w_goal: 200.0
  w_goal_theta: 10.0
  free_goal_vel: false
  goal_follows_person: true    # goals are in the person's frame: they move with the person
  # solver
  n_poses: 8
  iterations: 6
  line_search: 4        # step sizes tried per LM iteration (1, 0.5, 0.25, 0.1: the first N)
  lm_lambda: 0.1
  # command and safety filter
  goal_tolerance: 0.0   # m; > 0: hold still this near the goal of a standing person
  hold_speed: 0.3       # m/s, the person speed under which goal_tolerance holds
  cmd_dt: 0.2           # s, control period
  safety_filter: true
  safety_dist: 0.65     # m
  safety_horizon: 2.0   # s
  safety_yield: true    # after braking, step aside when the command's predicted clearance < safety_dist
  yield_grid: [6, 5]    # candidate commands (n_v, n_w) over the limits
  yield_horizon: 1.0    # s, clearance checked this far ahead (person as predicted and at constant velocity)
  yield_steps: 5
  yield_margin: 0.3     # m, a replacement command keeps safety_dist + this
  # warm-start sanity reset
  reset_start_dist: 1.0 # m
  reset_goal_dist: 1.5  # m
