# Disturbances and sensor of an experiment (scara_sim.disturbance), shared by all nodes.
# SI units. All off by default: the default scenario's only imperfection is model mismatch
# (controller.yaml nominal.mismatch.* x robot.yaml, plus the plant's bar inertia and friction).
/**:
  ros__parameters:
    disturbance:
      periodic:                # tau = k sin(lambda t + phi), paper Section 4
        enabled: false
        amplitude: [1.0, 1.0, 1.0, 1.0]   # k [N m] (paper gives no value)
        frequency: 25.1327412287          # lambda [rad/s] = 4 Hz (paper gives no value)
        phase: 0.0                        # phi [rad]
      non_periodic:            # tau = a sin(q_d) - c sin(dq_d), paper Section 4
        enabled: false
        a: 2.0
        c: 1.0
      random_phase:            # not repeating: phase uniform in [0, 2 pi) per iteration
        enabled: false
        amplitude: [0.2, 0.2, 0.2, 0.2]   # [N m]
        frequency: 25.1327412287          # [rad/s]
    sensor:
      noise_enabled: false
      noise_q: 1.0e-6          # position noise std [rad]
      noise_dq: 1.0e-4         # velocity noise std [rad/s]
      quantization_enabled: false
      counts_per_rev: 8388608  # 23-bit encoder
    seed: 12345
    dense_points: 8            # the continuous error: true motion vs the B-spline path at
                               # t_n + j dt / 8 (j = 0..7) of every interval (1: samples only)
