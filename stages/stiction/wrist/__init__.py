"""The robot side of thesis appendix A (SPEC D): plain functions, no I/O.

Modules, one per concern:

* :mod:`~stages.stiction.wrist.power`: actuator power ``P = I^2 R_w + K_e w I`` (A.1-A.3).
* :mod:`~stages.stiction.wrist.tare`: the force/torque tare ``W_tare = W_inst - W_init`` (A.4a).
* :mod:`~stages.stiction.wrist.smoothing`: exponential smoothing at the control rate (A.4b).
* :mod:`~stages.stiction.wrist.frames`: the move to the end-effector frame
  ``W_ee = Ad_{ee2ft}^T W_ft`` (A.5-A.8).
* :mod:`~stages.stiction.wrist.mass`: the static end-effector mass subtraction
  ``W_net = W_raw - Ad_{g_ft2ecga}^T [0, 0, m g, 0, 0, 0]^T`` (A.16-A.18).

Wrenches are ``[f; tau]`` (N, N m) as in :mod:`stages.stiction.wrench`, whose transform
convention they share: ``g_ab`` is the pose of frame ``a`` in frame ``b`` and
``W_a = Ad_{g_ab}^T W_b``. A sensor reading is the wrench the robot's wrist exerts on the
end effector through the sensor, expressed at the sensor's origin in its axes (frame
``ft``): a hanging end effector of mass ``m`` reads ``+m g`` along the upward vertical.
"""
