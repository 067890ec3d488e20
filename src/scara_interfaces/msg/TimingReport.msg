# The controller's timing of one iteration (controller_node.timing_stats), sent after
# ~/learn; between runs, what the last run left.
string run_id                    # the run the controller was reset for last
bool learnt                      # the stats and events below are of a learnt run
TimeStats period_us              # period between /joint_states arrivals
TimeStats jitter_us              # |period - dt|
TimeStats compute_us             # control-law time per sample
int32 late_periods               # arrivals more than 1.5 dt after the previous one
LearningEvent[] learning_events  # the supervisor's actions while learning this iteration
string diverged                  # why the run was stopped ("" = it was not)
string[] path_refused            # later /planned_path messages refused (never applied)
int32 refused_inactive           # states refused while the controller was not active
