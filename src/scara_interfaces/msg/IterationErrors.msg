# Error indices of one iteration (scara_control.metrics.IterationErrors), joints 1-4,
# in degrees (deg/s for ev_max_deg_s). Published on /iteration_errors.
# header.stamp: the run's last sample; header.frame_id: the run id.
std_msgs/Header header
int32 iteration                  # from 1
# measured (sensor) state at the samples
float64[4] e_max_deg             # max |e|
float64[4] e_ave_deg             # mean |e|
float64[4] e_rms_deg             # sqrt(mean e^2)
float64[4] ev_max_deg_s          # max |de|
# the true (plant) state; the four fields below are set only when true_motion is true
bool true_motion
float64[4] e_true_max_deg        # at the samples
float64[4] e_true_rms_deg
float64[4] e_cont_max_deg        # over dense time between the samples
float64[4] e_cont_rms_deg
int32 dense_points               # points per sample interval of the continuous error
