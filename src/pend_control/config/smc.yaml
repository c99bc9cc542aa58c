# Boundary-layer sliding mode with the outer cart loop (lambda1 = lambda2 = 1, phi = 0,
# k_x = k_v = 0 is seed 003's law).
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: utfpr2022
    lambda1: 4.0
    lambda2: 30.0
    phi: 0.3
    k_x: 0.08
    k_v: 0.12
    theta_ref_max: 0.1396
    u_max: 100.0
