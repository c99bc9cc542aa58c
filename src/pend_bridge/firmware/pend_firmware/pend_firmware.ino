// Firmware of the UTFPR cart-pole on an Arduino Due, protocol v2 (docs/bridge.md).
//
// Main loop every Ts = 10 ms (thesis, SPEC section 4): getSerialData() -> updateInfo() ->
// checkLimits() -> controlPlant() | goTo() | host PWM -> INFO. Encoders on interrupts (quadrature,
// both channels), PWM + direction to the H-bridge, end switches, the on-board cascade PI-DF
// (pend_pidf.h, the same law as pend_control), the host heartbeat and the limit trip latched
// until RESET. Framing, CRC and parsing are in pend_protocol.cpp, tested on the host
// (src/pend_bridge/test/test_firmware.py); firmware_emulator implements the same rules in Python.
//
// Build: Arduino IDE or arduino-cli with the "Arduino SAM Boards" core, board "Arduino Due
// (Native USB Port)", or ../build_due.sh CORE_DIR (the same recipe, no IDE: docs/bridge.md). pend_protocol.h/.cpp and pend_pidf.h are symbolic links to the portable
// files one folder up (on a system without symlinks, copy them into this folder).
//
// PIN MAP and ENCODER SCALES below are this project's assumptions (the thesis does not list them):
// check them against your rig before the first START.
#include "pend_pidf.h"
#include "pend_protocol.h"

using namespace pend;

// ---- hardware (adapt to the rig) -----------------------------------------------------------------
const int PIN_CART_A = 2, PIN_CART_B = 3;        // cart encoder (quadrature)
const int PIN_POLE_A = 4, PIN_POLE_B = 5;        // pole encoder (quadrature)
const int PIN_PWM = 6, PIN_DIR = 7;              // H-bridge: PWM duty and direction
const int PIN_FAN = 8;                           // cooling fan PWM
const int PIN_END_LEFT = 9, PIN_END_RIGHT = 10;  // end switches, active low
const int PWM_BITS = 12;  // analogWrite bits (named so: PWM_RESOLUTION is a macro of the Due core)
const double CART_COUNTS_PER_RAIL = 20000.0;     // encoder counts over 100 % of the rail
const double POLE_COUNTS_PER_TURN = 2400.0;      // 600 PPR x 4 (quadrature)

// ---- rules ---------------------------------------------------------------------------------------
const uint32_t TS_MS = 10;
const double TS = 0.01;
const double CONTROL_LIMIT_PCT = 70.0;           // on-board controller output clamp
const double THETA_REF_MAX_PCT = 100.0 * 10.0 / 180.0;   // outer loop output, 10 deg
const double CART_MIN_PCT = 5.0, CART_MAX_PCT = 95.0;    // checkLimits()
const double THETA_MAX_PCT = 20.0;                        // 36 deg of 180
const uint32_t PWM_TIMEOUT_MS = 100;             // host PWM holds this long
const double GOTO_KP = 0.5, GOTO_KD = 0.2, GOTO_LIMIT_PCT = 25.0, GOTO_TOL_PCT = 0.5;

volatile int32_t cart_count = 0, pole_count = 0;
int32_t cart_zero = 0, pole_zero = 0;
bool connected = false, control_on = false, manual = false, able = false;
bool ref_x = false, ref_theta = false, limit_trip = false, host_lost = false;
double setpoint_pct = 50.0, goto_pct = 50.0, host_pwm = 0.0, pwm = 0.0;
double last_x_pct = 0.0;
uint32_t host_pwm_ms = 0, host_ms = 0, seq = 0, next_ms = 0;
double gains[8] = {-95.7, -445.0, -1.27, 0.010, 0.088, 0.008, 0.078, 0.250};  // Table 14
CascadePIDF<double> cascade;   // double: the same numbers as pend_control (see the host test)
Parser parser;

// ---- encoders ------------------------------------------------------------------------------------
// x4 decoding: at an edge of A the count goes up when A == B afterwards, at an edge of B when A != B
void isr_cart_a() { cart_count += digitalRead(PIN_CART_A) == digitalRead(PIN_CART_B) ? 1 : -1; }
void isr_cart_b() { cart_count += digitalRead(PIN_CART_A) != digitalRead(PIN_CART_B) ? 1 : -1; }
void isr_pole_a() { pole_count += digitalRead(PIN_POLE_A) == digitalRead(PIN_POLE_B) ? 1 : -1; }
void isr_pole_b() { pole_count += digitalRead(PIN_POLE_A) != digitalRead(PIN_POLE_B) ? 1 : -1; }

// ---- output --------------------------------------------------------------------------------------
static void send(const Frame &f) {
  char out[MAX_FRAME_LEN + 4];
  size_t n = encode(f, out, sizeof out);
  if (n) SerialUSB.write(out, n);
}

static void motor(double pct) {
  pct = pct > 100.0 ? 100.0 : (pct < -100.0 ? -100.0 : pct);
  digitalWrite(PIN_DIR, pct >= 0 ? HIGH : LOW);
  analogWrite(PIN_PWM, (int)(fabs(pct) / 100.0 * ((1 << PWM_BITS) - 1) + 0.5));
}

static void stop_all() {
  connected = control_on = manual = false;
  host_pwm = 0.0;
  host_pwm_ms = 0;
}

static void send_gains() {
  Frame g = {C_GAIN, 8, {}};
  for (int k = 0; k < 8; ++k) g.values[k] = gains[k];
  send(g);
}

// ---- getSerialData() -----------------------------------------------------------------------------
static void obey(const Frame &f, uint32_t now) {
  host_ms = now;   // any valid host frame feeds the heartbeat
  switch (f.command) {
    case C_START:
      connected = true;    // v2: a latched LIMIT_TRIP / HOST_LOST stays until RESET
      { Frame v = {C_VER, 1, {(double)PROTOCOL_VERSION}}; send(v); }
      send_gains();
      break;
    case C_STOP: stop_all(); break;
    case C_VER: { Frame v = {C_VER, 1, {(double)PROTOCOL_VERSION}}; send(v); } break;
    case C_SETX: cart_zero = cart_count; ref_x = true; break;
    case C_SET0: pole_zero = pole_count; ref_theta = true; break;
    case C_SPX: setpoint_pct = f.values[0]; break;
    case C_POSX:
      if (connected && ref_x && !control_on) { goto_pct = f.values[0]; manual = true; }
      break;
    case C_FAN_SPD: analogWrite(PIN_FAN, (int)(f.values[0] / 100.0 * ((1 << PWM_BITS) - 1))); break;
    case C_PWM: host_pwm = f.values[0]; host_pwm_ms = now; break;
    case C_CTRL:
      if (f.values[0] != 0 && connected && able) {
        control_on = true; manual = false;
        cascade.init(gains, TS, CONTROL_LIMIT_PCT, THETA_REF_MAX_PCT);
      } else if (f.values[0] == 0) {
        control_on = false;
      }
      break;
    case C_GAIN:
      for (int k = 0; k < 8; ++k) gains[k] = f.values[k];
      if (control_on) cascade.init(gains, TS, CONTROL_LIMIT_PCT, THETA_REF_MAX_PCT);
      send_gains();
      break;
    case C_HB: break;
    case C_RESET: limit_trip = host_lost = false; break;
    default: break;   // INFO from a host: ignored
  }
}

static void get_serial_data(uint32_t now) {
  Frame f;
  while (SerialUSB.available() > 0)
    if (parser.feed((uint8_t)SerialUSB.read(), f)) obey(f, now);
  if (connected && now - host_ms > HEARTBEAT_TIMEOUT_MS) {
    stop_all();          // the host is gone: nothing keeps moving
    host_lost = true;
  }
}

// ---- updateInfo(), checkLimits(), the motor ------------------------------------------------------
static double wrap_pct(double p) {
  double w = fmod(p + 100.0, 200.0);
  return (w < 0 ? w + 200.0 : w) - 100.0;
}

static double decide(double x_pct, double theta_pct, double v_pct) {
  bool end_switch = digitalRead(PIN_END_LEFT) == LOW || digitalRead(PIN_END_RIGHT) == LOW;
  bool cart_ok = ref_x && x_pct >= CART_MIN_PCT && x_pct <= CART_MAX_PCT && !end_switch;
  bool was_able = able;
  able = cart_ok && ref_theta && fabs(theta_pct) <= THETA_MAX_PCT;
  bool fresh = host_pwm_ms != 0 && (uint32_t)(millis() - host_pwm_ms) <= PWM_TIMEOUT_MS;
  bool driving = control_on || manual || (fresh && host_pwm != 0.0);
  if (!connected || limit_trip || host_lost) return 0.0;
  if (manual) {
    if (!cart_ok) { manual = false; limit_trip = true; return 0.0; }
    double err = goto_pct - x_pct;
    if (fabs(err) < GOTO_TOL_PCT && fabs(v_pct) < GOTO_TOL_PCT) { manual = false; return 0.0; }
    double u = GOTO_KP * err - GOTO_KD * v_pct;
    return u > GOTO_LIMIT_PCT ? GOTO_LIMIT_PCT : (u < -GOTO_LIMIT_PCT ? -GOTO_LIMIT_PCT : u);
  }
  if (!able) {
    if (driving && was_able) { control_on = false; limit_trip = true; }   // latched until RESET
    return 0.0;
  }
  if (control_on) return cascade.step(x_pct, theta_pct, setpoint_pct);
  return fresh ? host_pwm : 0.0;
}

static uint16_t flags() {
  uint32_t now = millis();
  bool fresh = host_pwm_ms != 0 && now - host_pwm_ms <= PWM_TIMEOUT_MS;
  return (connected ? 1 : 0) | (control_on ? 2 : 0) | (able ? 4 : 0) | (manual ? 8 : 0) |
         (ref_x ? 16 : 0) | (ref_theta ? 32 : 0) | (fresh ? 64 : 0) | (limit_trip ? 128 : 0) |
         (host_lost ? 256 : 0);
}

void setup() {
  pinMode(PIN_CART_A, INPUT_PULLUP); pinMode(PIN_CART_B, INPUT_PULLUP);
  pinMode(PIN_POLE_A, INPUT_PULLUP); pinMode(PIN_POLE_B, INPUT_PULLUP);
  pinMode(PIN_END_LEFT, INPUT_PULLUP); pinMode(PIN_END_RIGHT, INPUT_PULLUP);
  pinMode(PIN_DIR, OUTPUT);
  analogWriteResolution(PWM_BITS);
  motor(0.0);
  attachInterrupt(digitalPinToInterrupt(PIN_CART_A), isr_cart_a, CHANGE);
  attachInterrupt(digitalPinToInterrupt(PIN_CART_B), isr_cart_b, CHANGE);
  attachInterrupt(digitalPinToInterrupt(PIN_POLE_A), isr_pole_a, CHANGE);
  attachInterrupt(digitalPinToInterrupt(PIN_POLE_B), isr_pole_b, CHANGE);
  SerialUSB.begin(115200);
  next_ms = millis();
}

void loop() {
  uint32_t now = millis();
  if ((int32_t)(now - next_ms) < 0) return;
  next_ms += TS_MS;
  get_serial_data(now);
  noInterrupts();
  int32_t c = cart_count - cart_zero, p = pole_count - pole_zero;
  interrupts();
  double x_pct = 100.0 * c / CART_COUNTS_PER_RAIL;
  double theta_pct = wrap_pct(200.0 * p / POLE_COUNTS_PER_TURN);   // a turn is 200 % (360 deg)
  double v_pct = (x_pct - last_x_pct) / TS;
  last_x_pct = x_pct;
  pwm = decide(x_pct, theta_pct, v_pct);
  motor(pwm);
  double x_sent = x_pct > 200.0 ? 200.0 : (x_pct < -200.0 ? -200.0 : x_pct);  // INFO's range
  Frame info = {C_INFO, 7, {(double)seq, (double)now, x_sent, theta_pct, pwm, setpoint_pct,
                            (double)flags()}};
  seq++;
  send(info);
  SerialUSB.write("\r\n");
}
