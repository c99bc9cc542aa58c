"""labsim: test data for the diagnosis from engines that share nothing with the estimator.

Three generators of closed-loop recordings of the UTFPR cart-pole, each with its own equations and
its own friction method, neither importing ``pend_plant``'s kernel, model or effects nor anything
of ``pend_id.diagnosis`` (the one thing shared is the percent <-> SI conversion of
``pend_plant.units``, used when writing the thesis CSV files):

* :mod:`labsim.hybrid`: event-driven hybrid integration with scipy ``solve_ivp``; dry friction
  (Coulomb, Stribeck; rail and pivot) is exact: stuck bodies are held by a computed constraint
  force and slip when it exceeds the breakaway level;
* :mod:`labsim.bullet`: PyBullet (DIRECT mode), a URDF cart-pole written at run time, its own
  0.1 ms integrator, dry joint friction as a velocity motor with a force limit;
* :mod:`labsim.mujoco_engine`: MuJoCo, an MJCF cart-pole written at run time, its semi-implicit
  integrator at 0.1 ms, dry joint friction as MuJoCo's soft ``frictionloss`` constraint, viscous
  friction and the cables' pull as its joint damping and stiffness. The campaigns alternate the
  first two (their stored draws); ``--generators mujoco`` makes every realisation in MuJoCo.

All run the experiment as a lab does (:mod:`labsim.lab`): LQR balancing designed on the nominal
model from quantised encoder positions, excitation added to the command, set-point steps, an
actuator gain the diagnosis is not told. :mod:`labsim.realise` draws a realisation (hidden effect,
size, gain, weights, excitation, seeds) and writes it as thesis CSV files plus ``truth.json``;
:mod:`labsim.campaign` runs the diagnosis over many of them.
"""
