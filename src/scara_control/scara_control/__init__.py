"""ROS-free control laws (Eq. 6-10 of the paper and baselines), the batch engine and metrics."""
