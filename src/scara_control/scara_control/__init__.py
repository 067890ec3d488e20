"""Fuzzy adaptive iterative learning control, batch engine, controller/coordinator/replay nodes."""
