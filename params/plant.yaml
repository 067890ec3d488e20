# The simulated robot (plant node): mass-distribution choices of the Pinocchio model, joint
# friction, actuator limits and the integrator. Geometry and masses are robot.* in robot.yaml.
plant:
  ros__parameters:
    model:
      bar_inertia: uniform   # equivalent bar: 'uniform' rod or 'lumped' (point masses at ends)
      ee_inertia: 1.0e-5     # end-effector (screw shaft + tool) inertia about z [kg m^2]
                             # (assumed; reflected through the screw: x (2 pi / h)^2)
    friction:
      viscous: 0.05          # viscous coefficient per joint [N m s/rad] (assumed, modest)
      coulomb: 0.25          # Coulomb torque per joint [N m] (assumed; peak path torque ~38)
      smoothing_velocity: 0.01  # tanh smoothing of the Coulomb term [rad/s]
    limits:
      torque: 0.0            # |tau_i| limit [N m]; 0 disables clipping
    integrator:
      scheme: adaptive       # 'adaptive': Cash-Karp 5(4) with error control inside each 1 ms
                             # hold interval (most intervals take one step, those near a
                             # velocity reversal sub-step); 'rk4': classical RK4 in `substeps`
                             # fixed sub-steps (the plant before issue 18: 1e-4 off at 1 ms)
      substeps: 1            # rk4: sub-steps per 1 ms plant step; adaptive: largest step dt/substeps
      tolerance: 3.0e-11     # adaptive: local error per step on each actuated theta [rad]
      velocity_tolerance: 3.0e-10  # adaptive: the same on each dtheta [rad/s] (binding: gives
                             # 5e-11 rad / 3e-10 rad/s over an iteration, 20x below the
                             # 1e-9 rad / 1e-8 rad/s target; src/scara_sim/README.md)
      method: tree           # 'tree' (constraintDynamics on the Pinocchio tree) or 'reduced'
      stabilization: 20.0    # Baumgarte rate of the tree method's drift correction [rad/s]
      implementation: auto   # tree step: compiled (scara_step C++) | fast (Python, scalar) |
                             # reference (numpy) | auto (compiled if built, else fast)
    engine: pinocchio        # physics engine: 'pinocchio' (default) or 'mujoco' (generated MJCF)
    mujoco:                  # used with engine: mujoco (src/scara_sim/README.md, "MuJoCo")
      integrator: RK4        # mj_step with MuJoCo's 'RK4' | 'implicitfast' | 'Euler', friction
                             # as MuJoCo joint damping (viscous) + frictionloss (coulomb);
                             # 'project_rk4_on_mj_forward': the project's RK4 on mj_forward and
                             # its tanh friction per stage (not MuJoCo stepping);
                             # timestep = dt / integrator.substeps
      timeconst: 0.002       # solref time constant of the loop and screw equalities [s]
      dampratio: 1.0         # solref damping ratio
      impedance: 0.9999      # solimp dmin (0.9999: as hard as MuJoCo allows; MuJoCo's 0.9)
      impedance_max: 0.9999  # solimp dmax (MuJoCo's default 0.95)
      friction_timeconst: 0.002  # solreffriction time constant of the frictionloss rows [s]
      friction_impedance: 0.9999 # solimpfriction dmin = dmax (MuJoCo's default 0.9 / 0.95)
      solver_iterations: 50  # Newton solver iterations
      solver_tolerance: 1.0e-12  # Newton solver tolerance
      screw: armature        # 'armature' (end-effector inertia on the upper slide, exact) or
                             # 'equality' (end-effector hinge + soft joint equality)
