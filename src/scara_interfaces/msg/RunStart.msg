# The plant's answer to a reset: the run that the next start will play.
int32 iteration
string run_id
int64 start_ns                   # stamp of sample 0 (sim time)
int64 dt_ns                      # sample period
