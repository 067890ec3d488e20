# Geometry and masses of the simulated robot (paper Table 1), SI units.
# Shared by every node ('/**'); the controller's nominal model is these values times
# the named factors nominal.mismatch.* of controller.yaml (plant and model disagree there).
/**:
  ros__parameters:
    robot:
      a_x: 0.286        # |x| of the actuator axes A_i [m]
      a_y: 0.132        # |y| of the actuator axes A_i [m]
      b: 0.300          # proximal link length [m]
      l: 0.600          # distal parallelogram length [m]
      r: 0.100          # moving-platform radius [m]
      h: 0.010          # lead-screw pitch [m]
      m_b: 0.5101       # proximal link mass [kg]
      m_l: 0.2670       # one distal bar's mass (two bars per limb) [kg]
      m_1: 0.9789       # upper sub-platform mass (limbs 1, 3) [kg]
      m_2: 0.8914       # lower sub-platform mass (limbs 2, 4) [kg]
      g: 9.81           # gravity along -z [m/s^2]
      platform_gap: 0.0 # upper above lower sub-platform attachments at phi = 0 [m]
