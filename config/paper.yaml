# The paper's Section VI scenario, faithful (Yang, Li & Li, IEEE TSMC-B 2013).
#
# A valid ROS 2 --params-file: one section per node (ros__parameters), nested maps are dotted
# parameter names; `/**/<node>` keys reach the node in any namespace (the stack runs in /wip). `wip-paper`, `wip-bringup` and launch/wip.launch.py read the same file.
# Values marked [paper] are printed in the paper; [choice] marks a value the paper leaves open,
# with the reason. Corrections of typesetting errors are in the README ("Reproducing the paper").
# Floats keep a decimal point: ROS types parameters from the YAML (15 would be an integer).

/**/plant:
  ros__parameters:
    vehicle:                  # [paper] Section VI; formulas of eq 17 as printed
      M: 15.0                 # kg, platform + pendulum
      m: 2.0                  # kg, each wheel
      I_w: 1.0                # kg*m^2, each wheel
      I_M: 20.0               # kg*m^2, platform + pendulum
      L: 1.0                  # m
      d: 1.0                  # m, track width
      R: 0.5                  # m, wheel radius
      g: 9.81                 # [choice] not printed; standard gravity
      inertia_convention: printed   # [choice] eq 17 as printed ('physical' swaps I_M, I_w)
    disturbance:              # [paper] d_alpha = 0.5 sin t, d_v = [0.3 cos 2t, 0.3 sin t/2, 0.3 sin t]
      d_v1: {amplitude: 0.3, frequency: 2.0, phase: 1.5707963267948966}   # cos = sin(+pi/2)
      d_v2: {amplitude: 0.3, frequency: 0.5, phase: 0.0}
      d_v3: {amplitude: 0.3, frequency: 1.0, phase: 0.0}
      d_alpha: {amplitude: 0.5, frequency: 1.0, phase: 0.0}
      scale: 1.0
    initial:
      yaw: -3.0               # [paper] "the initial yaw angle is set as zeta1 = -3 rad", literally
      s: 0.0                  # [choice] start of the path
      tilt: 0.0               # [choice] upright
      omega: 0.0              # [choice] at rest in yaw
      v: 0.084                # [paper] m/s
      tilt_rate: 0.0          # [choice]
      x: 0.0
      y: 0.0
    sim:
      control_period: 0.001   # [choice] s; torque held (ZOH) over it; 1 kHz as a motor drive
      substeps: 1             # [choice] RK4 steps per period (plant time constants ~0.5 s)
      duration: 5.0           # [paper] s
      pacing: lockstep        # [choice] deterministic ROS graph (see DESIGN.md "Time")
      fall_tilt: 1.2          # [choice] rad; the model is singular at pi/2
      continuous_step: 0.0    # continuous closed-loop form uses control_period
    lockstep_timeout: 1.0     # s wall, wait for each torque before counting a miss
    start_timeout: 30.0       # s wall, wait for the graph before the first step

/**/trajectory_generator:
  ros__parameters:
    agict:
      neurons: 65             # [paper] l = 65
      max_order: 3            # [choice] monomials of degree 1..3, graded lexicographic, first 65
      input_scale: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]   # [choice] tanh of the raw inputs (eq 2)
      normalize: false        # [choice] no 1/sqrt(l) scaling (eq 1 has none)
      k1: 1.0                 # [choice] 1/s^2, eq 70: double pole at -1 (overdamped, comfort)
      k2: 2.0                 # [choice] 1/s
      gamma_w: 0.5            # [paper] "Gamma_W = diag[0.5, 1]" for an l-vector: 0.5 I
      sigma: 0.05             # [paper]
      Q_W: [1.0, 1.0]         # [choice] eq 79, identity
      w0_magnitude: 0.05      # [paper] "random variable with a magnitude of 0.05": +-0.05
      w0_draw: signs          # [choice] +-w0_magnitude with random signs ('uniform': in (-w0, w0))
      honn_inputs: eq73       # [paper] eq 73's z = [zeta2d, zeta2d_dot, s, v, zeta3d, zeta3d_dot]
                              # (16 of 65 neurons active here; 'errors': all active, README)
      seed: 0                 # [choice] signs of the initial weights
      law: paper              # eq 74 as printed
      K_s: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # unused by the paper law
      honn_limit: .inf
      tilt_limit: .inf
      tilt_acc_limit: .inf
    shaping:
      enabled: false          # [paper] constant commands, no shaping
      time_constant: 0.1
      accel_limit: 0.3
      yaw_accel_limit: 0.5
      stale_accel: 0.5        # only a stale cmd_vel is ramped
      yaw0: 0.0               # [paper] desired yaw -0.05 t starts at 0
    geometry: {R: 0.5, d: 1.0}
    cmd_timeout: 0.5          # s (sim time), DESIGN.md

/**/reference_model:
  ros__parameters:
    lqr:
      q: [5.0, 10.0]          # [paper] Q = diag[5, 10] (yaw, tilt)
      q_rate: [0.0, 0.0]      # [paper] Q_bar of eq 30 has no rate weight
      M_d: [15.0, 15.0]       # [paper] M_d = diag[15, 15]
      t0: 0.0
      tf: 3.0                 # [paper] horizon 3 s
      horizon_mode: finite    # [paper] eqs 33-34 with P(tf) = 0, s(tf) = 0
      after_tf: restart       # [choice] the run (5 s) outlasts the horizon: a new 3 s window
      grid_step: 0.001        # s, table of P(t), N(t) (cubic Hermite in between)

/**/adaptive_controller:
  ros__parameters:
    adaptive:
      K: [40.0, 50.0]                 # [paper] K = diag[40, 50]
      gamma_theta: [2.0, 2.0, 2.0, 2.0]   # [paper] "diag[2, 2]" for a 4-vector Theta: 2 I
      theta0: [0.27, 0.28, 0.16, 0.25]    # [paper]
      gamma_z: [1.0, 1.0]             # [choice] constant Gamma (the printed factorisation has
                                      # no solution), 1/s: the reference model's bandwidth
      switching: tanh                 # [choice] Remark 6
      boundary_width: 0.003           # [choice] rad/s; Tc/eps = 0.33, clean at 1 kHz (DESIGN)
      theta_deadzone: 0.0             # paper: no modification
      theta_leakage: 0.0
      theta_max: .inf
      z_at_gain_jump: continuous      # [choice] at the LQR window restart (3 s) shift eta_l so
                                      # that z stays continuous: the Lyapunov argument of eqs
                                      # 51-58 needs it; 'jump' = z jumps by dLambda e (README)
    geometry: {R: 0.5, d: 1.0}
    safety:
      torque_limit: .inf      # [paper] "we do not consider any constraints on the input torques"
      tilt_limit: 1.2         # rad, fault latch (zero torque)
      state_timeout: 0.1      # s

/**/baseline_controller:
  ros__parameters:
    baseline:
      k11: 12.0               # [paper]
      k12: 12.0
      k31: 12.0
      k32: 12.0
      model_error: 0.1        # [paper] "10% model uncertainty"; wip-paper runs -10 % and +10 %
      model:                  # the nominal model (= the true vehicle)
        M: 15.0
        m: 2.0
        I_w: 1.0
        I_M: 20.0
        L: 1.0
        d: 1.0
        R: 0.5
        g: 9.81
        inertia_convention: printed
      compensate_disturbance: true   # [paper] the printed tau2 contains d2 and d3
      disturbance:            # the controller's copy of the disturbance model (= the plant's)
        d_v1: {amplitude: 0.3, frequency: 2.0, phase: 1.5707963267948966}
        d_v2: {amplitude: 0.3, frequency: 0.5, phase: 0.0}
        d_v3: {amplitude: 0.3, frequency: 1.0, phase: 0.0}
        d_alpha: {amplitude: 0.5, frequency: 1.0, phase: 0.0}
        scale: 1.0
    geometry: {R: 0.5, d: 1.0}
    safety:
      torque_limit: .inf
      tilt_limit: 1.2
      state_timeout: 0.1

/**/command:
  ros__parameters:
    profile:                  # [paper] zeta2d_dot = 0, zeta1d = -0.05 t
      times: [0.0]
      v: [0.0]
      omega: [-0.05]
      interpolation: step
    publish_period: 0.02      # s (sim time)

scenarios:                    # not a node: named overlays read by wip-paper, bringup, launch
  ros__parameters:
    realtime_pacing:
      description: applied by itself whenever the plant runs realtime pacing; Tc = 2 ms, the
        period this 2-core machine sustains with the separate-process graph (README,
        Realtime); eps = 3e-3 stays clean at 2 ms with the one-period delay (Tc/eps = 0.67,
        DESIGN)
      plant:
        sim: {control_period: 0.002}
    paper:
      description: Section VI, 5 s, as printed
    paper_yaw_3deg:
      description: Section VI with the initial yaw read as -3 degrees instead of -3 rad
      plant:
        initial:
          yaw: -0.05235987755982988
