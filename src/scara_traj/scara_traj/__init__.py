"""B-spline pick-and-place path and joint references, trajectory node."""
