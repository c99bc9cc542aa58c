name: londrina2022
description: >-
  Cart-pole of the UTFPR Londrina 2022 LQR / sliding-mode study (seed 003): pole of length
  0.478 m pivoted at its end (centre of mass at l/2), with the study's three friction cases.
  The study commands the cart force directly, so the actuator gain is 1 N per "%" and the
  command is the force in newtons.
source: seed 003 (TCC UTFPR Londrina 2022) Tables 1-2, eqs. 35-36, 49-50, 59; SPEC.md section 5
plant:
  cart_mass: 0.5676           # M, kg
  pole_mass: 0.16985          # m, kg
  pole_com_distance: 0.239    # l/2, m (pole length l = 0.478 m)
  # J about the centre of mass: the study's code uses m l^2 / 12 = 3.234e-3 kg m^2, its Table 1
  # prints 0.0129 kg m^2. The code's value is the default; set plant.pole_inertia to compare.
  pole_inertia: 3.2340e-3
  gravity: 9.81
  rail_length: 0.0            # the study simulates an unbounded rail
  sample_time: 0.01
actuator:
  gain: 1.0                   # N per unit command: the command is the force in N
  saturation: 100.0
effects: []
cases:
  frictionless:
    effects: []
  viscous:
    effects:
      - {id: cart_viscous, b_v: 5.4}
      - {id: pole_viscous, b_v: 2.4e-3}
  general:
    effects:
      - {id: cart_coulomb, b_c: 7.0e-2}
      - {id: cart_viscous, b_v: 2.0e-2}
      - {id: cart_stribeck, b_s: 3.0e-2, eta_s: 5.0e-2}
      - {id: pole_coulomb, b_c: 3.0e-3}
      - {id: pole_viscous, b_v: 1.0e-3}
      - {id: pole_stribeck, b_s: 2.0e-3, eta_s: 4.0e-2}
