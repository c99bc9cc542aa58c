// Protocol v2 of the cart-pole firmware (docs/bridge.md): framing, CRC-16, a streaming parser and
// an encoder, in portable C++ (no Arduino headers) so that the sketch includes it and the host
// compiles and tests it against the same vectors as the Python side (test_vectors.txt).
#ifndef PEND_PROTOCOL_H
#define PEND_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

namespace pend {

const int PROTOCOL_VERSION = 2;
const size_t MAX_FRAME_LEN = 128;   // body between '<' and '>', CRC included
const int MAX_FIELDS = 8;
const uint32_t HEARTBEAT_TIMEOUT_MS = 500;

// Why a frame was dropped: the same fixed set as pend_bridge.protocol.REASONS.
enum Reason { R_CRC, R_NO_CRC, R_SYNTAX, R_UNKNOWN_COMMAND, R_FIELD_COUNT, R_FIELD_VALUE,
              R_TRUNCATED, R_TOO_LONG, R_COUNT, R_OK = -1 };
const char *reason_name(int reason);

enum Command { C_START, C_STOP, C_VER, C_SETX, C_SET0, C_SPX, C_POSX, C_FAN_SPD, C_PWM, C_CTRL,
               C_GAIN, C_INFO, C_HB, C_RESET, C_COUNT };

struct Field {
  bool integer;
  int decimals;
  double lo, hi;
};

struct CommandSpec {
  const char *name;
  int nfields;
  Field fields[MAX_FIELDS];
  bool allows_empty;   // VER: no data as a query
};

const CommandSpec &spec(int command);
int command_by_name(const char *name, size_t len);

struct Frame {
  int command;
  int nvalues;
  double values[MAX_FIELDS];
};

uint16_t crc16(const uint8_t *data, size_t len);

// Decode the bytes between '<' and '>'. Returns R_OK and fills frame, or the reason. v2: the body
// ends in '*' and the CRC-16 in four hex digits (except a VER frame, for negotiation with a v1 peer).
int decode(const char *body, size_t len, Frame &frame);

// Encode a frame into out (size cap, NUL-terminated). Returns its length, or 0 if a value is
// out of range / not finite / not an integer where one is needed, or the frame would be too long.
size_t encode(const Frame &frame, char *out, size_t cap, bool with_crc = true);

// Streaming parser: feed() one byte at a time; returns true when `frame` holds a new good frame.
class Parser {
 public:
  Parser();
  bool feed(uint8_t byte, Frame &frame);
  void reset();
  uint32_t frames, malformed, skipped;
  uint32_t errors[R_COUNT];   // bounded: one counter per reason
  int last_reason;

 private:
  void bad(int reason);
  char buf_[MAX_FRAME_LEN + 1];
  size_t len_;
  bool in_frame_;
};

}  // namespace pend

#endif
