"""cfjax: the dynamic complementarity-free contact model and contact-implicit MPC, in JAX.

Layout: ``scene`` (the FR3, tray and object in MuJoCo), ``contacts`` (φ̃, J̃ from MuJoCo or MJX),
``model`` (eqs. 1–9), ``sim`` (MuJoCo as the plant).
"""

import os

# XLA's CPU fusion emitters make MJX's articulated kinematics ~500x slower (measured: a batch-64
# contact query 7.4 s with them, 12 ms without). The flag only affects the CPU backend; it must be
# set before JAX starts its backend, so import cfjax before running any JAX computation.
if "xla_cpu_use_fusion_emitters" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_use_fusion_emitters=false").strip()

__version__ = "0.1.0"
