// See pend_protocol.h. Mirrors pend_bridge/protocol.py rule for rule; test_vectors.txt holds the
// frames both are tested on.
#include "pend_protocol.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

namespace pend {

static const double INF = HUGE_VAL;

static const CommandSpec SPECS[C_COUNT] = {
    {"START", 0, {}, false},
    {"STOP", 0, {}, false},
    {"VER", 1, {{true, 0, 0, 9999}}, true},
    {"SETX", 0, {}, false},
    {"SET0", 0, {}, false},
    {"SPX", 1, {{false, 2, 0.0, 100.0}}, false},
    {"POSX", 1, {{false, 2, 0.0, 100.0}}, false},
    {"FAN_SPD", 1, {{true, 0, 0, 100}}, false},
    {"PWM", 1, {{false, 2, -100.0, 100.0}}, false},
    {"CTRL", 1, {{true, 0, 0, 1}}, false},
    {"GAIN", 8, {{false, 4, -1e4, 1e4}, {false, 4, -1e4, 1e4}, {false, 4, -1e4, 1e4},
                 {false, 4, 1e-4, 100.0}, {false, 4, -1e4, 1e4}, {false, 4, -1e4, 1e4},
                 {false, 4, -1e4, 1e4}, {false, 4, 1e-4, 100.0}}, false},
    {"INFO", 7, {{true, 0, 0, 4294967295.0}, {true, 0, 0, 4294967295.0},
                 {false, 3, -200.0, 200.0}, {false, 3, -100.0, 100.0},
                 {false, 2, -100.0, 100.0}, {false, 2, 0.0, 100.0}, {true, 0, 0, 65535}}, false},
    {"HB", 0, {}, false},
    {"RESET", 0, {}, false},
};

static const char *REASON_NAMES[R_COUNT] = {"crc", "no_crc", "syntax", "unknown_command",
                                            "field_count", "field_value", "truncated",
                                            "too_long"};

const char *reason_name(int reason) {
  return reason >= 0 && reason < R_COUNT ? REASON_NAMES[reason] : "ok";
}

const CommandSpec &spec(int command) { return SPECS[command]; }

int command_by_name(const char *name, size_t len) {
  for (int c = 0; c < C_COUNT; ++c)
    if (strlen(SPECS[c].name) == len && memcmp(SPECS[c].name, name, len) == 0) return c;
  return -1;
}

uint16_t crc16(const uint8_t *data, size_t len) {
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < len; ++i) {
    crc ^= (uint16_t)data[i] << 8;
    for (int b = 0; b < 8; ++b) crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
  }
  return crc;
}

// Python's str.strip() whitespace within ASCII
static bool is_space(char c) {
  return c == ' ' || (c >= '\t' && c <= '\r') || (c >= 0x1c && c <= 0x1f);
}

static bool is_digit(char c) { return c >= '0' && c <= '9'; }

// ^[+-]?\d+$
static bool match_int(const char *s, size_t n) {
  size_t i = 0;
  if (i < n && (s[i] == '+' || s[i] == '-')) ++i;
  if (i == n) return false;
  for (; i < n; ++i)
    if (!is_digit(s[i])) return false;
  return true;
}

// ^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$
static bool match_float(const char *s, size_t n) {
  size_t i = 0;
  if (i < n && (s[i] == '+' || s[i] == '-')) ++i;
  size_t d0 = i;
  while (i < n && is_digit(s[i])) ++i;
  bool int_digits = i > d0;
  if (i < n && s[i] == '.') {
    ++i;
    size_t f0 = i;
    while (i < n && is_digit(s[i])) ++i;
    if (!int_digits && i == f0) return false;
  } else if (!int_digits) {
    return false;
  }
  if (i < n && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    if (i < n && (s[i] == '+' || s[i] == '-')) ++i;
    size_t e0 = i;
    while (i < n && is_digit(s[i])) ++i;
    if (i == e0) return false;
  }
  return i == n;
}

static int parse_field(const Field &f, const char *s, size_t n, double &value) {
  while (n && is_space(*s)) { ++s; --n; }
  while (n && is_space(s[n - 1])) --n;
  char tmp[MAX_FRAME_LEN + 1];
  memcpy(tmp, s, n);
  tmp[n] = 0;
  if (f.integer) {
    if (!match_int(tmp, n)) return R_FIELD_VALUE;
    // exact for the |values| that can be in range; longer digit strings are out of range anyway
    value = strtod(tmp, 0);
  } else {
    if (!match_float(tmp, n)) return R_FIELD_VALUE;
    value = strtod(tmp, 0);
    if (!isfinite(value)) return R_FIELD_VALUE;
  }
  if (!(f.lo <= value && value <= f.hi)) return R_FIELD_VALUE;
  return R_OK;
}

int decode(const char *body, size_t len, Frame &frame) {
  for (size_t i = 0; i < len; ++i)
    if ((uint8_t)body[i] > 127) return R_SYNTAX;
  if (len > MAX_FRAME_LEN) return R_TOO_LONG;
  const char *star = 0;
  for (size_t i = len; i-- > 0;)
    if (body[i] == '*') { star = body + i; break; }
  size_t n = len;
  if (!star) {
    bool ver = (len == 3 && memcmp(body, "VER", 3) == 0) ||
               (len > 3 && memcmp(body, "VER#", 4) == 0);
    if (!ver) return R_NO_CRC;
  } else {
    size_t clen = len - (size_t)(star - body) - 1;
    if (clen != 4) return R_CRC;
    uint16_t want = 0;
    for (int k = 0; k < 4; ++k) {
      char c = star[1 + k];
      int v = (c >= '0' && c <= '9') ? c - '0' : (c >= 'A' && c <= 'F') ? c - 'A' + 10 : -1;
      if (v < 0) return R_CRC;
      want = (uint16_t)(want << 4 | v);
    }
    n = (size_t)(star - body);
    if (crc16((const uint8_t *)body, n) != want) return R_CRC;
  }
  // name: ^[A-Z][A-Z0-9_]*$ up to '#'
  size_t name_len = 0;
  while (name_len < n && body[name_len] != '#') ++name_len;
  if (name_len == 0 || !(body[0] >= 'A' && body[0] <= 'Z')) return R_SYNTAX;
  for (size_t i = 1; i < name_len; ++i) {
    char c = body[i];
    if (!((c >= 'A' && c <= 'Z') || is_digit(c) || c == '_')) return R_SYNTAX;
  }
  int cmd = command_by_name(body, name_len);
  if (cmd < 0) return R_UNKNOWN_COMMAND;
  const CommandSpec &sp = SPECS[cmd];
  frame.command = cmd;
  frame.nvalues = 0;
  const char *data = body + name_len + 1;
  size_t dlen = name_len < n ? n - name_len - 1 : 0;
  if (dlen == 0) {
    if (sp.nfields == 0 || sp.allows_empty) return R_OK;
    return R_FIELD_COUNT;
  }
  // count fields
  int count = 1;
  for (size_t i = 0; i < dlen; ++i) count += data[i] == ',';
  if (count != sp.nfields) return R_FIELD_COUNT;
  size_t start = 0;
  for (int k = 0; k < count; ++k) {
    size_t end = start;
    while (end < dlen && data[end] != ',') ++end;
    int r = parse_field(sp.fields[k], data + start, end - start, frame.values[k]);
    if (r != R_OK) return r;
    start = end + 1;
  }
  frame.nvalues = count;
  return R_OK;
}

size_t encode(const Frame &frame, char *out, size_t cap, bool with_crc) {
  if (frame.command < 0 || frame.command >= C_COUNT) return 0;
  const CommandSpec &sp = SPECS[frame.command];
  if (frame.nvalues != sp.nfields && !(sp.allows_empty && frame.nvalues == 0)) return 0;
  char body[MAX_FRAME_LEN * 4];
  size_t n = (size_t)snprintf(body, sizeof body, "%s", sp.name);
  for (int k = 0; k < frame.nvalues; ++k) {
    const Field &f = sp.fields[k];
    double v = frame.values[k];
    if (!isfinite(v)) return 0;
    char text[64];
    if (f.integer) {
      if (v != floor(v) || fabs(v) > 1e15) return 0;
      snprintf(text, sizeof text, "%.0f", v);
    } else {
      if (fabs(v) > 1e15) return 0;
      snprintf(text, sizeof text, "%.*f", f.decimals, v);
    }
    double wire = strtod(text, 0);
    if (!(f.lo <= wire && wire <= f.hi)) return 0;   // the receiver would drop it
    if (strcmp(text, "-0") == 0) strcpy(text, "0");
    n += (size_t)snprintf(body + n, sizeof body - n, "%c%s", k ? ',' : '#', text);
    if (n > MAX_FRAME_LEN) return 0;
  }
  if (with_crc) {
    uint16_t c = crc16((const uint8_t *)body, n);
    n += (size_t)snprintf(body + n, sizeof body - n, "*%04X", c);
  }
  if (n > MAX_FRAME_LEN || n + 3 > cap) return 0;
  out[0] = '<';
  memcpy(out + 1, body, n);
  out[n + 1] = '>';
  out[n + 2] = 0;
  return n + 2;
}

Parser::Parser() { reset(); frames = malformed = skipped = 0; memset(errors, 0, sizeof errors); last_reason = R_OK; }

void Parser::reset() { len_ = 0; in_frame_ = false; }

void Parser::bad(int reason) {
  ++malformed;
  ++errors[reason];
  last_reason = reason;
}

bool Parser::feed(uint8_t byte, Frame &frame) {
  if (byte == '<') {
    if (in_frame_) bad(R_TRUNCATED);
    len_ = 0;
    in_frame_ = true;
  } else if (!in_frame_) {
    if (!(byte == '\r' || byte == '\n' || byte == ' ' || byte == '\t')) ++skipped;
  } else if (byte == '>') {
    in_frame_ = false;
    int r = decode(buf_, len_, frame);
    len_ = 0;
    if (r == R_OK) { ++frames; return true; }
    bad(r);
  } else if (len_ >= MAX_FRAME_LEN) {
    bad(R_TOO_LONG);
    len_ = 0;
    in_frame_ = false;
    ++skipped;
  } else {
    buf_[len_++] = (char)byte;
  }
  return false;
}

}  // namespace pend
