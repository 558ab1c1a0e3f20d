"""Hardware drivers: FANUC Stream Motion and RMI, force/torque sensors, a real-time clock.

Each driver implements an interface of :mod:`vfal.interfaces`, converts units and frames at its
own boundary (FANUC mm/deg/W-P-R, sensor counts) and is tested against a protocol-faithful fake
on 127.0.0.1. Nothing here imports MuJoCo or the simulator.
"""
