# Discrete LQR on the utfpr2022 linearisation, Q = diag(q_x, q_xdot, q_theta, q_thetadot), R = r.
/**:   # any node name: a renamed controller (__node:=...) still matches
  ros__parameters:
    model: utfpr2022
    q_x: 1.0
    q_xdot: 1.0
    q_theta: 1.0
    q_thetadot: 1.0
    r: 1.0
    q_int: 0.0                # > 0: integral action on the cart position
    discrete: 1.0
    u_max: 100.0
