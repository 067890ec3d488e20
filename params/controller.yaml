# Control laws (src/scara_control/README.md, docs/laws.md). SI units. Read by the controller
# node and the batch engine (scara_control.config.load_experiment). controller.name: any
# installed law (entry points 'scara.laws'; built in: fuzzy_adaptive_ilc, d_ilc, pd_ilc,
# ocl_pd_ilc, noilc, feedforward_pd). 'controller.*' is what every law shares; each law's
# own parameters are in its section (<name>.*); a law installed from another package takes
# its defaults unless a section for it is added here or set with --set <name>.<key>=...
controller:
  ros__parameters:
    controller:
      name: fuzzy_adaptive_ilc
      kp0: [24000.0, 24000.0, 24000.0, 24000.0]   # Kp0, Eq. 26 [N m/rad]
      kd0: [120.0, 120.0, 120.0, 120.0]           # Kd0, Eq. 26 [N m s/rad]
      feedforward: true        # model torque feedforward of Figure 8 (nominal model)
      feedforward_sampling: average  # tau_ff held over [t_n, t_n+1]: the 'average' of both
                                     # ends, or the 'start' sample (docs/results.md: both)
      stability:
        action: error          # unstable discrete loop: error | warn | ignore
        delay: 0               # extra samples of delay assumed by the check
        stride: 10             # check every 10th sample of the path
        divergence_limit: 0.2  # stop a run when any |e| exceeds this [rad]
    fuzzy_adaptive_ilc:        # the paper's law, Eq. 6-10 (laws/fuzzy_adaptive_ilc.py)
      fuzzy_enabled: true      # Kp = Kp0 + dKp, Kd = Kd0 + dKd (Eq. 8; domains: fuzzy.*)
      shift: 1                 # learn u_k+1(n) from errors at n + 1
      backbone: true           # carries Eq. 6 (README)
      backbone_gain: 0.2541    # Eq. 6-7a scale c of the backbone (= PD-type, computed)
      q_cutoff: 26.6           # backbone Q filter [Hz]: nominal loop's lowest natural freq.
      adaptive:
        enabled: true          # zeta gamma_k term (Eq. 9-10)
        alpha: [82.0, 82.0, 82.0, 82.0, 82.0]     # Eq. 27
        lam: 340.0             # Lambda, Eq. 27 [1/s]
        regressor: full        # Phi = Y(q, dq, ddq_d); "bias" = Y(q, dq, 0) has rank 3
        regressor_at: reference  # Phi at (q_d, dq_d); 'measured' is ~0.45 ms per step
        normalize: true        # Phi scaled so alpha is the peak gain on y (README)
        current_iteration: false # Eq. 10 discretised for the ZOH: gamma_k(n) learns from
                                 # y_k(n+1) at the iteration end (README)
      robust:
        enabled: true          # D sat(y), Eq. 9
        d: [2.0, 2.0, 2.0, 2.0]  # [N m] (paper gives no value)
        sat_width: 1.0         # boundary layer of sat(y) [rad/s] (paper gives no value)
    # Learning gains of the ILC baselines: computed by `python -m scara_control.gain_design`
    # from the nominal model's lifted loop (scale c minimising ||I - c Gamma G||_2; README).
    d_ilc:                     # D-type ILC (laws/d_ilc.py)
      shift: 1                 # learn u_k+1(n) from errors at n + 1
      gamma_d: [96.2, 96.2, 96.2, 96.2]          # 0.8015 Kd0 [N m s/rad]
    pd_ilc:                    # PD-type ILC (laws/pd_ilc.py)
      shift: 1
      gamma_p: [6100.0, 6100.0, 6100.0, 6100.0]  # 0.2541 Kp0 [N m/rad]
      gamma_d: [30.5, 30.5, 30.5, 30.5]          # 0.2541 Kd0 [N m s/rad]
    ocl_pd_ilc:                # open-closed-loop PD-ILC, Eq. 6-7 (laws/ocl_pd_ilc.py)
      shift: 1
      alpha: 0.2               # Eq. 7b alpha (paper gives no value)
      beta: 0.2                # Eq. 7b beta (paper gives no value)
      gain: 0.0340             # Eq. 7a scale c (computed)
    # feedforward_pd (Figure 8, laws/feedforward_pd.py) has no parameters of its own
    noilc:                     # norm-optimal ILC (laws/noilc.py; README, 'Norm-optimal ILC')
      weights: [1.0, 1.0, 1.0, 1.0]  # W: joint position-error weights
      w_rel: 1.0e-4          # rule: w = (0.01 ||W^1/2 G||_2)^2: modes down to 1 % of the
                             # strongest learn at least half their error per iteration
      subsamples: 1          # m: cost on the nominal model's positions at t_n + j dt/m
                             # (j = 1..m; 1 = sampled-only law). 1: measured closer to
                             # the hold floor than m = 8 (README, 'The error between')
      sample_weight: 4.0     # m > 1: sample rows' weight vs between-sample rows
      supervisor: true       # watch the run: rollback, raise w, stop learning (events)
      rise_factor: 1.1       # an error score above 1.1 x the best so far rolls back
      w_raise: 10.0          # w_rel x 10 at each rollback
      max_raises: 3          # then learning stops on the best iteration's memory
      averaging: true        # once the error stops falling: gain 1/(j+1), j iterations
                             # since: u = mean of the one-shot updates (noise averages out)
      stall_ratio: 0.99      # starts when a score exceeds 0.99 x the previous one (the
                             # noise-free default falls >= 2 %/iteration up to it. 15)
      min_gain: 0.05         # the averaging gain's floor (keeps tracking slow changes)
    fuzzy:                     # FuzzyConfig (scara_control.fuzzy), paper Section 3.2
      e_min: [-0.05, -0.01, -0.05, -0.01]   # [rad]
      e_max: [0.05, 0.01, 0.05, 0.01]       # [rad]
      de_min: [-0.01, -0.01, -0.01, -0.01]  # [rad/s]
      de_max: [0.05, 0.05, 0.05, 0.05]      # [rad/s]
      kp_min: -500.0           # dKp range [N m/rad]
      kp_max: 2000.0
      kd_min: -80.0            # dKd range [N m s/rad]
      kd_max: 120.0
      mapping: zero_centred    # Table 2: ZO at the centre of each domain (docs/fuzzy.md)
      outside: saturate
      output_points: 601
      evaluation: surface      # precomputed surface, linear on kink-following triangles;
                               # 'exact' = full inference per call (docs/fuzzy.md)
      surface_resolution: 32   # grid intervals per unit of the fuzzy domain (even)
    nominal:                   # the controller's own robot model: the robot's parameters
      mismatch:                # (robot.*, params/robot.yaml, the plant's) x these factors;
                               # a --set robot.X moves plant and model together (README)
        a_x: 1.0               # geometry exact
        a_y: 1.0
        b: 1.0
        l: 1.0
        r: 1.0
        h: 1.0
        m_b: 0.8500294059988237  # = 0.4336 / 0.5101: model m_b 0.4336 kg (~0.85 x)
        m_l: 1.150187265917603   # = 0.3071 / 0.2670: 0.3071 kg (~1.15 x)
        m_1: 0.8799673102461948  # = 0.8614 / 0.9789: 0.8614 kg (~0.88 x)
        m_2: 1.1398923042405207  # = 1.0161 / 0.8914: 1.0161 kg (~1.14 x)
                               # (exact ratios: the model of before issue 20 bit for bit)
        g: 1.0
        platform_gap_offset: 0.0  # model gap = robot.platform_gap + this [m]
      ee_inertia: 8.0e-6       # 0.8 x the plant's 1e-5 (model.ee_inertia, plant.yaml; an
                               # absolute value): end-effector inertia, used by noilc only
                               # (the paper's Eq. 3a has none) [kg m^2]
