"""Ground reactions predicted from kinematics alone (no force plates).

The whole-body dynamics give the external wrench the ground must supply: with the
coordinates of inverse kinematics low-passed (6 Hz, as the rest of stage 1), the rates of
the system's linear momentum **P** and angular momentum **H**\\ :sub:`O` about the ground
origin balance gravity and the ground wrench,

    F_ground = dP/dt − m g,        M_ground,O = dH_O/dt − r_com × m g .

(This is the same wrench as the six pelvis free-joint generalised forces of inverse
dynamics without external loads, but already in Cartesian form: those rotational
generalised forces are projections on the non-orthogonal joint axes, not moments.)

That wrench is distributed over contact points fixed in the foot bodies (heel medial and
lateral, lateral midfoot, first and fifth metatarsal heads on ``calcn``; the hallux and the
lesser toes on ``toes``), each able to push with a unilateral normal force and a friction
force inside a cone of coefficient μ (linearised as a four-sided pyramid), and each
available only when it is near the floor and slow: its strength ramps smoothly to zero with
height and speed, as in Skals et al. [1]_ after Fluit et al. [2]_. Per frame a bounded
linear least-squares problem is solved (:func:`scipy.optimize.lsq_linear`): the wrench
balance, weighted heavily, and a small penalty on each force divided by its strength,
which shares the load between points (the least-squares counterpart of the papers'
polynomial recruitment criterion).

The result is written per foot (force, centre of pressure on the floor, free torque about
the floor normal) as an OpenSim ExternalLoads pair (``.sto`` + XML, force and point in
ground, applied to ``calcn_r`` / ``calcn_l``), the same form as measured plates, so
inverse dynamics and static optimisation run unchanged.

Everything numerical is NumPy/SciPy (:mod:`kneetribo.msk.grf.wrench`,
:mod:`kneetribo.msk.grf.predict`); OpenSim is called only in :func:`model_contact_points` and
:func:`model_kinematics`. The parts:

- :mod:`~kneetribo.msk.grf.settings` — options and result types;
- :mod:`~kneetribo.msk.grf.wrench` — the required wrench and its distribution over contact
  points (NumPy/SciPy);
- :mod:`~kneetribo.msk.grf.predict` — the per-frame prediction and the pipeline step;
- :mod:`~kneetribo.msk.grf.contact_points` — contact points from the foot markers;
- :mod:`~kneetribo.msk.grf.kinematics` — momenta and point paths along an IK motion (OpenSim);
- :mod:`~kneetribo.msk.grf.output` — the prediction as OpenSim ExternalLoads.

References
----------
.. [1] Skals S, Jung MK, Damsgaard M, Andersen MS (2017). Prediction of ground reaction
   forces and moments during sports-related movements. Multibody Syst Dyn 39:175–195.
.. [2] Fluit R, Andersen MS, Kolk S, Verdonschot N, Koopman HFJM (2014). Prediction of
   ground reaction forces and moments during various activities of daily living.
   J Biomech 47:2321–2329.
.. [3] Winter DA (2009). Biomechanics and Motor Control of Human Movement, 4th ed.
   Wiley (6-Hz low-pass of gait kinematics).
"""
