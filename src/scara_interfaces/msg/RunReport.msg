# The plant's report of its current or last run (plant_node ~/run_report).
string mode                      # lockstep | realtime
string run_id
bool finished                    # the last sample was published
float64 wall_s                   # wall time of the run (NaN: not measured, no run ended)
int32 refused                    # commands refused during the run
int32 stray                      # commands that came between runs
string aborted                   # why the run was aborted ("" = it was not)
string[] path_refused            # later /planned_path messages refused (never applied)
int32 refused_inactive           # commands refused while the plant was not active
# realtime mode only (zeros in lockstep, and before a realtime run ended)
int32 steps
int32 late_steps                 # steps integrated with the last command (none arrived)
TimeStats tick_lateness_us
# the true state of the finished run, row-major float64 (empty until finished):
# x (samples, 8) at the samples; x_dense (samples - 1, dense_points - 1, 8) in between
int32 samples
int32 dense_points
float64[] x
float64[] x_dense
