# Control laws (src/scara_control/README.md). SI units. Read by the controller node and the
# batch engine (scara_control.config.load_experiment). Valid controller.name values:
# fuzzy_adaptive_ilc, d_ilc, pd_ilc, ocl_pd_ilc, feedforward_pd.
controller:
  ros__parameters:
    controller:
      name: fuzzy_adaptive_ilc
      kp0: [24000.0, 24000.0, 24000.0, 24000.0]   # Kp0, Eq. 26 [N m/rad]
      kd0: [120.0, 120.0, 120.0, 120.0]           # Kd0, Eq. 26 [N m s/rad]
      feedforward: true        # model torque feedforward of Figure 8 (nominal model)
      fuzzy_enabled: true      # Kp = Kp0 + dKp, Kd = Kd0 + dKd (Eq. 8)
      adaptive:
        enabled: true          # zeta gamma_k term (Eq. 9-10)
        alpha: [82.0, 82.0, 82.0, 82.0, 82.0]     # Eq. 27
        lam: 340.0             # Lambda, Eq. 27 [1/s]
        regressor: full        # Phi = Y(q, dq, ddq_d); "bias" = Y(q, dq, 0) has rank 3
        regressor_at: reference  # Phi at (q_d, dq_d); 'measured' is ~0.45 ms per step
        normalize: true        # Phi scaled so alpha is the peak gain on y (README)
        current_iteration: true  # gamma_k(t) used in the step it is computed (Eq. 9-10)
      robust:
        enabled: true          # D sat(y), Eq. 9
        d: [2.0, 2.0, 2.0, 2.0]  # [N m] (paper gives no value)
        sat_width: 1.0         # boundary layer of sat(y) [rad/s] (paper gives no value)
      ilc:
        shift: 1               # baselines learn u_k+1(n) from errors at n + 1
        d_gamma_d: [120.0, 120.0, 120.0, 120.0]        # D-type gain [N m s/rad]
        pd_gamma_p: [24000.0, 24000.0, 24000.0, 24000.0]  # PD-type gain on e [N m/rad]
        pd_gamma_d: [120.0, 120.0, 120.0, 120.0]       # PD-type gain on de [N m s/rad]
        ocl_alpha: 0.2         # Eq. 7b alpha (paper gives no value)
        ocl_beta: 0.2          # Eq. 7b beta (paper gives no value)
      stability:
        action: error          # unstable discrete loop: error | warn | ignore
        delay: 0               # extra samples of delay assumed by the check
        stride: 10             # check every 10th sample of the path
        divergence_limit: 0.2  # stop a run when any |e| exceeds this [rad]
    fuzzy:                     # FuzzyConfig (scara_control.fuzzy), paper Section 3.2
      e_min: [-0.05, -0.01, -0.05, -0.01]   # [rad]
      e_max: [0.05, 0.01, 0.05, 0.01]       # [rad]
      de_min: [-0.01, -0.01, -0.01, -0.01]  # [rad/s]
      de_max: [0.05, 0.05, 0.05, 0.05]      # [rad/s]
      kp_min: -500.0           # dKp range [N m/rad]
      kp_max: 2000.0
      kd_min: -80.0            # dKd range [N m s/rad]
      kd_max: 120.0
      mapping: linear
      outside: saturate
      output_points: 601
    nominal:                   # the controller's own robot model: geometry exact, every
      a_x: 0.286               # mass off by 10-15 % (the plant uses params/robot.yaml)
      a_y: 0.132
      b: 0.300
      l: 0.600
      r: 0.100
      h: 0.010
      m_b: 0.4336              # 0.85 x 0.5101
      m_l: 0.3071              # 1.15 x 0.2670
      m_1: 0.8614              # 0.88 x 0.9789
      m_2: 1.0161              # 1.14 x 0.8914
      g: 9.81
      platform_gap: 0.0
