"""Stage 1, musculoskeletal simulation: gait trials → knee joint reaction per gait cycle.

Submodules:

- :mod:`kneetribo.msk.gait_cycles` — gait events, cycles, normalisation (NumPy only);
- :mod:`kneetribo.msk.pipeline` — the OpenSim 4.6 pipeline (scale, IK, ID, static
  optimisation, joint reaction), with an on-disk cache. OpenSim is imported only inside the
  functions that need it, so importing this package never loads OpenSim.
"""
