"""The cart-pole in MuJoCo: a third engine, its own integrator and its own (soft) constraint solver.

The model is MJCF written at run time, as a MuJoCo user writes a cart-pole: the cart a body on a
``slide`` joint along +x, the pole a body on a ``hinge`` about +y at the cart (positive rotation
tips the pole's top toward +x, the project's theta), its centre of mass ``l`` above the pivot with
inertia ``I`` about it (the thesis' convention), gravity -z. MuJoCo's default integrator
(semi-implicit Euler, joint damping implicit) at a 0.1 ms step, a hundred steps per 10 ms sample.
Why so fine: at 1 ms the scheme's error reads as pivot damping in closed loop, as PyBullet's did
(``bench/engine_step.py --generator mujoco``: a nothing-hidden realisation fitted with pole_viscous
gives 7.9e-4 N m s/rad at 1 ms, 1.9e-4 at 0.25 ms, 2.0e-4 at 0.1 ms, 0.7e-4 at 0.05 ms and 0.9e-4 at
0.025 ms; the hybrid engine's realisation of the same draw: 0), about the campaign's median pivot
viscous truth; the first MuJoCo campaign, at 1 ms, was stopped for it at 51 of 180 realisations.

The hidden mechanical effects, with MuJoCo's own elements wherever it has one:

* dry friction (Coulomb, Stribeck; rail and pivot): the joint's ``frictionloss``, which MuJoCo
  solves as a *soft* constraint (its default ``solreffriction``: a 20 ms time constant, impedance
  0.9-0.95): the force is whatever brings the joint's acceleration to a reference of
  -v / (0.95 * 0.01 s), within +-frictionloss. So below breakaway a joint creeps instead of
  sticking exactly, and a joint the drive brakes harder than that reference is pushed *with* its
  motion by up to the full level: not Coulomb friction, as MuJoCo's users get it
  (``bench/mujoco_friction.py`` measures it on a campaign). ``HardFrictionMujocoEngine``
  (generator ``mujoco_hard``) sets the time constant to two steps, the smallest MuJoCo advises.
  For Stribeck the level b_c + b_s exp(-(v/eta)^2) is set every step from the joint's speed;
* viscous friction and back-EMF: the joint's ``damping`` (integrated implicitly by MuJoCo);
* the cables' pull: the slide joint's ``stiffness`` about ``springref`` x0;
* air drag on the pole and the bias force: applied generalised forces (``qfrc_applied``),
  recomputed every step; the actuator force likewise (a ``motor`` with gear 1 would be the same
  generalised force).

An input delay that is not a multiple of the step and an actuator lag are applied as in the
PyBullet engine (:func:`labsim.lab.step_forces`: exact impulse of the switch, the lag's exact mean).
"""

import math

import numpy as np

from . import lab

DT = 1e-4
SOFT_FRICTION = 0.02
"""MuJoCo's default time constant of a friction constraint (``solreffriction``), s."""
HARD_FRICTION = 2 * DT
"""The smallest MuJoCo advises (two steps): its friction then opposes the motion but for the
hardest braking (engine ``mujoco_hard``)."""
MJCF = """<mujoco model="utfpr_cartpole">
  <option timestep="{dt}" gravity="{gx} 0 {mg}"/>
  <worldbody>
    <body name="cart">
      <joint name="slider" type="slide" axis="1 0 0" damping="{cart_b}" frictionloss="{cart_f}"
             stiffness="{k}" springref="{x0}" solreffriction="{tc} 1"/>
      <inertial pos="0 0 0" mass="{M}" diaginertia="1e-3 1e-3 1e-3"/>
      <body name="pole">
        <joint name="pivot" type="hinge" axis="0 1 0" damping="{pole_b}" frictionloss="{pole_f}"
               solreffriction="{tc} 1"/>
        <inertial pos="0 0 {l}" mass="{m}" diaginertia="{I} {I} 1e-6"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _mujoco():
    import mujoco
    return mujoco


class MujocoEngine:
    """The mechanics ``mech`` (:class:`labsim.lab.Mechanics`) in a MuJoCo model of its own, from
    ``state`` (x, xdot, theta, thetadot), with an optional first-order actuator lag ``tau`` s;
    ``params`` plant values other than the nominal ones (M, m, l, I, g). ``friction_tc``: the time
    constant of its friction constraints, s (MuJoCo's default :data:`SOFT_FRICTION`)."""
    friction_tc = SOFT_FRICTION

    def __init__(self, mech, state, tau=0.0, params=None):
        mj = self.mj = _mujoco()
        p = self.p = lab.plant_values(params)
        self.mech = mech
        self.lag = lab.Lag(tau)
        # a tilted rail (lab.plant_values): gravity turns about the y axis instead
        xml = MJCF.format(dt=DT, mg=-p['g'] * math.cos(p['tilt']),
                          gx=-p['g'] * math.sin(p['tilt']) if p['tilt'] else 0, M=p['M'], m=p['m'], l=p['l'], I=p['I'],
                          cart_b=mech.cart_b + mech.back_emf, pole_b=mech.pole_b,
                          cart_f=mech.cart_kinetic(0.0), pole_f=mech.pole_kinetic(0.0),
                          k=mech.spring_k, x0=mech.spring_x0, tc=self.friction_tc)
        self.model = mj.MjModel.from_xml_string(xml)
        self.data = mj.MjData(self.model)
        self.data.qpos[:] = [state[0], state[2]]
        self.data.qvel[:] = [state[1], state[3]]
        mj.mj_forward(self.model, self.data)

    def state(self):
        d = self.data
        return np.array([d.qpos[0], d.qvel[0], d.qpos[1], d.qvel[1]])

    def _step(self, F):
        mech, model, d = self.mech, self.model, self.data
        v, om = d.qvel[0], d.qvel[1]
        if mech.cart_bs:
            model.dof_frictionloss[0] = mech.cart_kinetic(v)
        if mech.pole_bs:
            model.dof_frictionloss[1] = mech.pole_kinetic(om)
        d.qfrc_applied[0] = F + mech.bias
        d.qfrc_applied[1] = -mech.drag * om * abs(om)
        self.mj.mj_step(model, d)

    def advance(self, pieces, play=None):
        """Integrate one sample given as pieces [(duration s, commanded force N)] summing to 10 ms
        (steps of DT); returns the state at its end; ``play`` is fed the cart position every step."""
        for F in lab.step_forces(pieces, DT, self.lag):
            self._step(F)
            if play is not None:
                play(self.data.qpos[0])
        return self.state()

    def energy(self):
        """Mechanical energy, J (:func:`labsim.lab.energy`; the cables' spring not counted)."""
        return lab.energy(self.state(), **self.p)


class HardFrictionMujocoEngine(MujocoEngine):
    """MuJoCo with its friction constraints as hard as it advises (:data:`HARD_FRICTION`)."""
    friction_tc = HARD_FRICTION


def factory(mech, state, tau):
    """The engine factory :func:`labsim.lab.run_experiment` takes."""
    return MujocoEngine(mech, state, tau)
