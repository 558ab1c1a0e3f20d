"""The simulated insertion cell (the only package that imports MuJoCo).

Rendering defaults to headless EGL (``MUJOCO_GL=egl``, Mesa on a CPU machine); set
``MUJOCO_GL`` before importing this package to choose another backend. It must be set before
MuJoCo is first imported, which is why it is done here.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
