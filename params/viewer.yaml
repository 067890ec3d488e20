# The viewer node (/robot_markers) and the markers the coordinator writes into every bag.
# The coordinator reads this file too, so live markers and bag markers agree.
viewer:
  ros__parameters:
    markers:
      every: 10          # robot markers for every k-th sample of a run, and its last [samples]
      trail: true        # draw the measured tool position over the current run
      triad_length: 0.05 # tool triad axis length [m]
      axis_length: 0.12  # drawn length of each actuator axis [m]
      screw_length: 0.10 # screw drawn above the upper platform / below the tool [m]
