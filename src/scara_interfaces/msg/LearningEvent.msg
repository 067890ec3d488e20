# One action of a learning supervisor (noilc: average, rollback, raise_w, stop_learning).
int32 iteration
string action
string reason
float64 w                        # the learning weight after the action (NaN: not given)
float64 w_rel                    # relative to the designed w (NaN: not given)
int32 to_iteration               # the iteration rolled back to (0: none)
