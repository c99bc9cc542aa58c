"""The cart-pole in PyBullet (DIRECT mode): another engine, its own integrator and friction solver.

The robot is a URDF written at run time: a fixed base, the cart on a prismatic joint along +x, the
pole on a revolute joint about +y at the cart (positive rotation tips the pole's top toward +x, the
project's theta), the pole's centre of mass at ``l`` above the pivot with inertia ``I`` about it
(the thesis' convention). PyBullet integrates it with its own semi-implicit scheme at 0.1 ms
(``setTimeStep``), a hundred steps per 10 ms sample. Why so fine: at 1 ms the scheme's error reads
as pivot damping in closed loop (``bench/engine_step.py``: a nothing-hidden realisation fitted with
pole_viscous gives 0.95e-3 N m s/rad at 1 ms, 0.24e-3 at 0.25 ms, 0.26e-3 at 0.1 ms, where it no
longer falls with the step; the hybrid engine's realisation of the same draw: 0), as large as the
pivot friction the campaign hides, so the PyBullet truths of pole_viscous understated the data's
damping by about 1e-3. The 0.25e-3 that remains is PyBullet's own, whatever its step.

Friction, as a PyBullet user builds it:

* dry friction (Coulomb, Stribeck; rail and pivot): the joint's velocity motor with target velocity
  0 and a force limit equal to the friction level (the usual PyBullet idiom: the constraint solver
  holds the joint still while the drive stays below the limit, and resists with the limit while it
  slides); for Stribeck the limit b_c + b_s exp(-(v/eta)^2) is updated every step from the joint's
  speed;
* viscous friction, back-EMF, air drag, the bias force and the actuator force: applied forces and
  torques (``applyExternalForce`` on the cart, ``applyExternalTorque`` on the pole), recomputed every
  step; PyBullet's own link damping is switched off and its default velocity motors disabled first.

An input delay that is not a multiple of the step is applied exactly in impulse: the step in which
the delayed command switches gets the time-weighted mean force. An actuator lag is integrated
exactly (exponential) over each step and applied as its mean over the step.
"""
import math
import os
import tempfile

import numpy as np

from . import lab

DT = 1e-4
URDF = """<?xml version="1.0"?>
<robot name="utfpr_cartpole">
  <link name="rail">
    <inertial><origin xyz="0 0 0"/><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="cart">
    <inertial><origin xyz="0 0 0"/><mass value="{M}"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial>
  </link>
  <link name="pole">
    <inertial><origin xyz="0 0 {l}"/><mass value="{m}"/>
      <inertia ixx="{I}" ixy="0" ixz="0" iyy="{I}" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="rail"/><child link="cart"/><origin xyz="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="1000" velocity="1000"/>
  </joint>
  <joint name="pivot" type="continuous">
    <parent link="cart"/><child link="pole"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
  </joint>
</robot>
"""


def _pybullet():
    import pybullet
    return pybullet


class BulletEngine:
    """The mechanics ``mech`` (:class:`labsim.lab.Mechanics`) in a PyBullet world of its own, from
    ``state`` (x, xdot, theta, thetadot), with an optional first-order actuator lag ``tau`` s."""

    def __init__(self, mech, state, tau=0.0, params=None):
        pb = self.pb = _pybullet()
        p = self.p = lab.plant_values(params)
        self.mech = mech
        self.lag = lab.Lag(tau)
        self.cid = pb.connect(pb.DIRECT)
        pb.resetSimulation(physicsClientId=self.cid)
        # the rail along the world's x axis; tilted (lab.plant_values), gravity turns instead
        pb.setGravity(-p['g'] * math.sin(p['tilt']) if p['tilt'] else 0.0, 0, -p['g'] * math.cos(p['tilt']),
                      physicsClientId=self.cid)
        pb.setTimeStep(DT, physicsClientId=self.cid)
        pb.setPhysicsEngineParameter(numSolverIterations=200, numSubSteps=0, physicsClientId=self.cid)
        fd, path = tempfile.mkstemp(suffix='.urdf', prefix='labsim_cartpole_')
        with os.fdopen(fd, 'w') as fh:
            fh.write(URDF.format(**p))
        try:
            self.body = pb.loadURDF(path, useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                    physicsClientId=self.cid)
        finally:
            os.unlink(path)
        for j in (-1, 0, 1):
            pb.changeDynamics(self.body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              lateralFriction=0.0, physicsClientId=self.cid)
        for j in (0, 1):    # PyBullet's default velocity motors would act as friction: off
            pb.setJointMotorControl2(self.body, j, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0,
                                     physicsClientId=self.cid)
        pb.resetJointState(self.body, 0, state[0], state[1], physicsClientId=self.cid)
        pb.resetJointState(self.body, 1, state[2], state[3], physicsClientId=self.cid)

    def close(self):
        if self.cid is not None:
            self.pb.disconnect(physicsClientId=self.cid)
            self.cid = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    def state(self):
        pb = self.pb
        (x, v, _, _), (th, om, _, _) = pb.getJointStates(self.body, [0, 1], physicsClientId=self.cid)
        return np.array([x, v, th, om])

    def _step(self, F):
        pb, mech, cid = self.pb, self.mech, self.cid
        x, v, th, om = self.state()
        if mech.cart_dry:
            pb.setJointMotorControl2(self.body, 0, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                     force=mech.cart_kinetic(v), physicsClientId=cid)
        if mech.pole_dry:
            pb.setJointMotorControl2(self.body, 1, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                     force=mech.pole_kinetic(om), physicsClientId=cid)
        fx = F + mech.cart_smooth(v, x)
        pos = pb.getLinkState(self.body, 0, physicsClientId=cid)[0]
        pb.applyExternalForce(self.body, 0, [fx, 0.0, 0.0], pos, pb.WORLD_FRAME, physicsClientId=cid)
        tq = mech.pole_smooth(om)
        if tq != 0.0:
            pb.applyExternalTorque(self.body, 1, [0.0, tq, 0.0], pb.WORLD_FRAME, physicsClientId=cid)
        pb.stepSimulation(physicsClientId=cid)

    def advance(self, pieces, play=None):
        """Integrate one sample given as pieces [(duration s, commanded force N)] summing to 10 ms
        (steps of DT); returns the state at its end; ``play`` is fed the cart position every step."""
        for F in lab.step_forces(pieces, DT, self.lag):
            self._step(F)
            if play is not None:
                play(self.state()[0])
        return self.state()

    def energy(self):
        """Mechanical energy, J (:func:`labsim.lab.energy`)."""
        return lab.energy(self.state(), **self.p)


def factory(mech, state, tau):
    """The engine factory :func:`labsim.lab.run_experiment` takes."""
    return BulletEngine(mech, state, tau)
