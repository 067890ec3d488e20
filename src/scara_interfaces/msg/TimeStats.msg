# Summary of a series of times (units in the field name of the message holding it).
# An empty series reads all zeros; mean NaN: not computed for this series.
float64 mean
float64 p50
float64 p99
float64 max
