"""Stage 1, musculoskeletal simulation: gait trials → knee joint reaction per gait cycle.

Submodules:

- :mod:`kneetribo.msk.gait_cycles` — gait events, cycles, normalisation (NumPy only);
- :mod:`kneetribo.msk.pipeline` — the OpenSim 4.6 pipeline (:func:`~kneetribo.msk.pipeline.run_msk`,
  :func:`~kneetribo.msk.pipeline.run_grf_prediction`), which runs the steps of
  :mod:`~kneetribo.msk.trial`, :mod:`~kneetribo.msk.markers`, :mod:`~kneetribo.msk.scaling`,
  :mod:`~kneetribo.msk.inverse_kinematics`, :mod:`~kneetribo.msk.ground_reactions`,
  :mod:`~kneetribo.msk.inverse_dynamics`, :mod:`~kneetribo.msk.static_optimization`,
  :mod:`~kneetribo.msk.joint_reaction`, :mod:`~kneetribo.msk.knee_pose` and
  :mod:`~kneetribo.msk.outputs`, each cached (:mod:`~kneetribo.msk.cache`);
- :mod:`kneetribo.msk.grf` — ground reactions predicted from kinematics.

OpenSim is imported only inside the functions that need it, so importing this package never
loads OpenSim.
"""
