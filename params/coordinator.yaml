# Iteration coordinator (scara_control coordinator_node). SI units.
coordinator:
  ros__parameters:
    iterations: 15          # iterations of the pick path (paper: 15)
    out_dir: ""             # run folder; "" = runs/ros_<date>_<time>
    startup_timeout: 60.0   # wait for plant, trajectory, controller at start [s]
    service_timeout: 10.0   # wait for one service answer [s]
    run_timeout: 10.0       # a run that gets no sample for this long stops the coordinator [s]
    record: true            # one rosbag2 MCAP bag per iteration under <out_dir>/bags
    session: ""             # run ids are '<session>-<k>'; "" = 8 random hex digits
