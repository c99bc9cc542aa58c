name: utfpr2022
description: >-
  White-box model of the UTFPR 2022 cart-pole (seed 000, "PI-DF com identificacao ARMAX"),
  Table 3 parameters and eqs. 43-47. No friction, drag or actuator dynamics: exactly the thesis'
  model, which is where its fit on the real plant falls short.
source: seed 000 (TCC UTFPR 2022) Table 3, eqs. 43-47; SPEC.md section 1
plant:
  cart_mass: 0.606            # M, kg
  pole_mass: 0.105            # m, kg
  pole_com_distance: 0.074    # l, m, pivot to centre of mass
  # I = m g l (T/2 pi)^2 from the measured small-swing period T = 0.96 s. That formula gives the
  # inertia about the PIVOT, but the thesis' equations use I as the inertia about the centre of
  # mass (they add m l^2). We keep the thesis' number so the model reproduces its A, B and
  # transfer functions; the physical value would be I - m l^2 = 1.225e-3 kg m^2.
  pole_inertia: 1.80e-3       # kg m^2
  gravity: 9.81
  rail_length: 0.866          # m, 0-100 % of the rail
  sample_time: 0.01           # Ts, s
actuator:
  # Not in the documents. Default from the real data's identified model: the first Markov
  # parameter of the thesis' ARMAX theta/PWM model (-0.0019922 %theta per %PWM = -6.26e-5 rad/%)
  # divided by that of this white-box model (-2.387e-4 rad/N) gives 0.262 N per % PWM.
  # `pend-id fit` re-estimates it (it is marked free).
  gain: 0.262                 # N per % PWM
  saturation: 100.0           # % PWM
effects: []
free: [actuator.gain]
