kind: arm
name: cefetmg2024
description: >-
  White-box model of the CEFET-MG 1-DOF helicopter arm (seed 002, Goncalves et al. 2024): an arm
  on a pivot lifted by a DC motor and propeller at its tip, potentiometer angle through a 10-bit
  ADC, arm limited to +-90 deg. Table 1 parameters; where Table 1 leaves the form of a law open
  (thrust, propeller drag), the coefficients are the ones the document's own linearisation
  (eq. 30) implies, see the comments.
source: seed 002 (CEFET-MG 2024) eqs. 2-10, Table 1, eq. 30; SPEC.md section 6
plant:
  arm_mass: 0.25              # m, kg (motor and propeller)
  arm_length: 0.25            # r_p, m
  # J_p: Table 1 prints 0.0156 kg m^2 = m r_p^2 rounded; eq. 30's A[3,0] = -27.75 = -m g r_p
  # cos 45deg / J_p holds with m r_p^2 = 0.015625 exactly (0.0156 would give -27.79).
  arm_inertia: 0.015625
  gravity: 9.81
  # K_ap: eq. 4 writes the air-resistance torque as K_ap theta, but eq. 30 has no such term in
  # A[3,0] and A[3,3] = -1.92 = -K_ap/J_p: the torque is K_ap thetadot (a damping).
  arm_damping: 0.03           # N m s/rad
  motor_inertia: 1.25e-5      # J_m, kg m^2
  motor_damping: 0.01         # K_visc, N m s/rad
  # Propeller drag and thrust: eq. 30's A[1,1] = -7121 and A[3,1] = 42.14 at the 45 deg trim
  # (6.5326 V) are matched by a drag torque k_d w^2 with k_d = 0.03 and a thrust k_f w^2 with
  # k_f = 1.0 (so w = 1.317 rad/s at 45 deg). Table 1's K_l = 5, K_a = 0.1, r_m = 0.01 do not
  # give these numbers in any product we could find; the document's Simulink diagram (Fig. 4)
  # is not in the text.
  propeller_drag: 0.03        # k_d, N m s^2/rad^2
  thrust_coefficient: 1.0     # k_f, N s^2/rad^2
  torque_constant: 0.01       # K_t, N m/A
  back_emf_constant: 0.01     # K_v, V s/rad
  inductance: 0.5             # L, H
  resistance: 1.0             # R_a, ohm
  angle_limit: 1.5707963267948966   # +-90 deg end stops (section 2.3)
  sensor_range: 1.5707963267948966  # the potentiometer covers -90..90 deg
  sample_time: 0.1            # Ts, s (section 3.1: Bode bandwidth, relay test)
actuator:
  v_min: 0.0                  # the ESC only drives the propeller one way
  # Not in the document: its controllers limit the command to 0-8.5 V, but its open-loop runs
  # apply 9 V (Fig. 12, the relay test), so the supply allows more. 12 V assumed.
  v_max: 12.0
effects:
  - id: adc_quantization      # 10-bit converter over the pot's 180 deg (0.176 deg per count)
    bits: 10
    span: 3.141592653589793
free: []
