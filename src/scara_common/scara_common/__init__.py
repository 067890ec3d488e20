"""Shared base of the SCARA cell: typed configuration, parameter files, ROS adapters.

Sits at the bottom of the import graph: it imports no other scara_* package.
"""
