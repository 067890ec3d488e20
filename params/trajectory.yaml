# Pick path of the paper's Section 4: 25 x 305 x 25 mm (lift, travel, descend) in 0.25 s
# (120 cycles per minute), sampled at 1 ms; smoothed by a quintic B-spline
# (src/scara_traj/README.md). SI units. End pose = start + travel along heading, same z,
# phi + rotation.
trajectory:
  ros__parameters:
    path:
      start: [-0.1525, 0.0, -0.55, 0.0]  # start pose (x, y, z, phi) [m, m, m, rad]
      lift: 0.025        # lift above the start/end height [m]
      travel: 0.305      # horizontal travel [m]
      heading: 0.0       # travel direction in the xy-plane, from +x [rad]
      rotation: 0.0      # end-effector rotation start -> end [rad] (paper silent: 0)
      duration: 0.25     # travelling time [s] (120 CPM)
      dt: 0.001          # sample time of the reference grid [s]
      max_cond: 10.0     # refuse poses with cond(J_h) or cond(A_h) above this [-]
