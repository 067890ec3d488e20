# Iteration coordinator (scara_control coordinator_node). SI units.
# iterations, out_dir, params_dir, mode, external_controller and serve belong to the launcher
# (--iterations, --out, --params, --realtime, --controller external, start_cell.sh; a node
# started by hand: -p NAME:=VALUE, defaults 15, runs/ros_<date>_<time>, the installed params,
# lockstep, false: the project's controller node, false): refused in this file and in --set.
# serve:=true: experiments come as goals of /coordinator/run_experiment.
coordinator:
  ros__parameters:
    startup_timeout: 60.0   # wait for plant, trajectory, controller at start [s]
    service_timeout: 10.0   # wait for one service answer [s]
    run_timeout: 10.0       # a run that gets no sample for this long stops the coordinator [s]
    record: true            # one rosbag2 MCAP bag per iteration under <out_dir>/bags
    session: ""             # run ids are '<session>-<k>'; "" = 8 random hex digits
