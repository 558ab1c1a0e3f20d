"""vfal: Vision-Force Admittance Learning for inserting deformable fasteners into moving holes."""

__version__ = "0.1.0"
