// Host test of the firmware's portable C++ (built by CMake from src/pend_bridge/test/test_firmware.py):
//   firmware_test vectors FILE      check CRC, decode and encode against the shared golden frames
//   firmware_test pidf-double G1 .. G8 TS U_MAX THETA_REF_MAX_PCT
//                                   read "x_pct theta_pct setpoint_pct" lines on stdin, print the
//                                   on-board cascade PI-DF's output per line, in double as the
//                                   firmware runs it (`pidf`: in float, for comparison only: its
//                                   integrators drift by ~5e-4 % PWM over 20 s)
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <string>
#include <vector>
#include <sstream>
#include <fstream>
#include <iostream>

#include "pend_pidf.h"
#include "pend_protocol.h"

using namespace pend;

static int failures = 0;

static void fail(const std::string &line, const std::string &why) {
  ++failures;
  std::cout << "FAIL: " << line << " : " << why << "\n";
}

static int check_vectors(const char *path) {
  std::ifstream in(path);
  if (!in) { std::cout << "cannot open " << path << "\n"; return 2; }
  std::string line;
  int cases = 0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    std::string kind, text;
    ss >> kind >> text;
    ++cases;
    if (kind == "crc") {
      std::string hex;
      ss >> hex;
      char got[8];
      snprintf(got, sizeof got, "%04X", crc16((const uint8_t *)text.data(), text.size()));
      if (hex != got) fail(line, std::string("crc ") + got);
      continue;
    }
    if (text.size() < 2 || text[0] != '<' || text[text.size() - 1] != '>') { fail(line, "bad frame"); continue; }
    // through the streaming parser, byte by byte, as the firmware reads its serial port
    Parser p;
    Frame f;
    bool got = false;
    for (size_t i = 0; i < text.size(); ++i) got = p.feed((uint8_t)text[i], f) || got;
    if (kind == "bad") {
      std::string reason;
      ss >> reason;
      if (got) fail(line, "decoded");
      else if (reason != reason_name(p.last_reason)) fail(line, std::string("reason ") + reason_name(p.last_reason));
      else if (p.errors[p.last_reason] != 1 || p.malformed != 1) fail(line, "counters");
      continue;
    }
    std::string name;
    ss >> name;
    std::vector<double> want;
    std::string v;
    while (ss >> v) want.push_back(strtod(v.c_str(), 0));
    if (!got) { fail(line, std::string("dropped: ") + reason_name(p.last_reason)); continue; }
    if (name != spec(f.command).name) { fail(line, "command"); continue; }
    if ((int)want.size() != f.nvalues) { fail(line, "value count"); continue; }
    for (int k = 0; k < f.nvalues; ++k)
      if (!(f.values[k] == want[k] && signbit(f.values[k]) == signbit(want[k]))) fail(line, "value " + std::to_string(k));
    if (kind == "good") {
      char out[MAX_FRAME_LEN + 4];
      size_t n = encode(f, out, sizeof out);
      if (n == 0 || text != out) fail(line, std::string("encoded as ") + (n ? out : "(refused)"));
    }
  }
  // the encoder refuses what the receiver would drop
  Frame g = {C_GAIN, 8, {1e12, 0, 0, 0.01, 0, 0, 0, 0.25}};
  char out[MAX_FRAME_LEN + 4];
  if (encode(g, out, sizeof out)) fail("encode GAIN 1e12", "accepted");
  Frame t = {C_GAIN, 8, {-1, 0, 0, 0.00004, 0, 0, 0, 0.25}};
  if (encode(t, out, sizeof out)) fail("encode Tf 4e-5", "accepted");
  Frame n = {C_PWM, 1, {NAN}};
  if (encode(n, out, sizeof out)) fail("encode PWM nan", "accepted");
  std::cout << (failures ? "FAILED " : "ok ") << cases << " cases, " << failures << " failures\n";
  return failures ? 1 : 0;
}

template <typename real>
static int run_pidf(int argc, char **argv) {
  if (argc < 13) { std::cout << "usage: pidf G1..G8 TS U_MAX THETA_REF_MAX_PCT\n"; return 2; }
  real g[8];
  for (int k = 0; k < 8; ++k) g[k] = (real)strtod(argv[2 + k], 0);
  CascadePIDF<real> c;
  c.init(g, (real)strtod(argv[10], 0), (real)strtod(argv[11], 0), (real)strtod(argv[12], 0));
  double x, th, sp;
  while (scanf("%lf %lf %lf", &x, &th, &sp) == 3) printf("%.17g\n", (double)c.step((real)x, (real)th, (real)sp));
  return 0;
}

int main(int argc, char **argv) {
  if (argc >= 3 && !strcmp(argv[1], "vectors")) return check_vectors(argv[2]);
  if (argc >= 2 && !strcmp(argv[1], "pidf")) return run_pidf<float>(argc, argv);
  if (argc >= 2 && !strcmp(argv[1], "pidf-double")) return run_pidf<double>(argc, argv);
  std::cout << "usage: firmware_test vectors FILE | pidf[-double] ...\n";
  return 2;
}
