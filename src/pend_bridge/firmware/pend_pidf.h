// The on-board cascade PI-DF (SPEC section 2), the same law as pend_control/pidf.py and
// cascade.py, step for step, in percent units (the firmware's). `real` is float on the Due.
#ifndef PEND_PIDF_H
#define PEND_PIDF_H

namespace pend {

template <typename real>
struct PIDF {
  real Kp, Ki, Kd, Tf, Ts, b, c, u_max;
  real i, D, e_prev, v_prev;
  bool have_prev;
  int saturated;   // sign of the saturation at the last step (0: none)

  void init(real kp, real ki, real kd, real tf, real ts, real umax, real bw = 1, real cw = 0) {
    Kp = kp; Ki = ki; Kd = kd; Tf = tf; Ts = ts; u_max = umax; b = bw; c = cw;
    reset();
  }
  void reset() { i = 0; D = 0; e_prev = 0; v_prev = 0; have_prev = false; saturated = 0; }

  real step(real y, real r) {
    real e = r - y;
    real v = c * r - y;
    if (have_prev) {
      real di = Ki * Ts * e_prev;
      int sign = di > 0 ? 1 : (di < 0 ? -1 : 0);
      // conditional integration: do not integrate further into the saturation
      if (!(saturated && sign == saturated)) {
        real next = i + di;
        i = next < -u_max ? -u_max : (next > u_max ? u_max : next);
      }
      D = D * (real(1) - Ts / Tf) + (Kd / Tf) * (v - v_prev);
    }
    e_prev = e;
    v_prev = v;
    have_prev = true;
    real p = Kp * (b * r - y);
    real u = p + i + D;
    if (u > u_max) { saturated = 1; return u_max; }
    if (u < -u_max) { saturated = -1; return -u_max; }
    saturated = 0;
    return u;
  }
};

// inner: theta [%] -> PWM [%]; outer: x [%] -> theta reference [%], limited to theta_ref_max [%]
template <typename real>
struct CascadePIDF {
  PIDF<real> inner, outer;
  real theta_ref;

  // gains: inner Kp, Ki, Kd, Tf, outer Kp, Ki, Kd, Tf (the GAIN frame's order)
  void init(const real g[8], real Ts, real u_max, real theta_ref_max_pct) {
    inner.init(g[0], g[1], g[2], g[3], Ts, u_max);
    outer.init(g[4], g[5], g[6], g[7], Ts, theta_ref_max_pct);
    theta_ref = 0;
  }
  void reset() { inner.reset(); outer.reset(); theta_ref = 0; }
  real step(real x_pct, real theta_pct, real setpoint_pct) {
    theta_ref = outer.step(x_pct, setpoint_pct);
    return inner.step(theta_pct, theta_ref);
  }
};

}  // namespace pend

#endif
