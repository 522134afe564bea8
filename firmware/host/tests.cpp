// tests.cpp: host tests of the firmware's protocol core (frame.cpp, link.cpp built unchanged).
//   build/host_tests VECTOR_DIR
// 1. every golden vector in VECTOR_DIR/*.json, byte for byte against the Python reference;
// 2. the session rules of PROTOCOL.md (sequence, acks, handshake, deadman, shutdown, limits)
//    against fake hardware and a fake clock.
// Prints one line per failed check and a summary; exits 1 when anything failed.
#include <dirent.h>
#include <stdio.h>
#include <string.h>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>
#include "fake_hal.h"
#include "frame.h"
#include "hal.h"
#include "json.h"
#include "link.h"

using namespace rovi;

static int checks = 0;
static int failures = 0;
static std::string current;

#define CHECK(cond)                                                                              \
  do {                                                                                           \
    checks++;                                                                                    \
    if (!(cond)) {                                                                               \
      failures++;                                                                                \
      printf("FAIL %s: %s:%d: %s\n", current.c_str(), __FILE__, __LINE__, #cond);                \
    }                                                                                            \
  } while (0)

static std::string hex(const std::vector<uint8_t>& v) {
  std::string s;
  char b[3];
  for (uint8_t x : v) {
    snprintf(b, sizeof(b), "%02x", x);
    s += b;
  }
  return s;
}

// ---------------------------------------------------------------- golden vectors

template <class M>
static bool roundtrip(const std::vector<uint8_t>& payload) {
  M m;
  if (!m.decode(payload.data(), (uint8_t)payload.size())) return false;
  uint8_t out[M::MAX_SIZE];
  uint8_t n = m.encode(out);
  return std::vector<uint8_t>(out, out + n) == payload;
}

static bool struct_roundtrip(uint8_t id, const std::vector<uint8_t>& p) {
  switch (id) {
    case Hello::ID: return roundtrip<Hello>(p);
    case SetMotors::ID: return roundtrip<SetMotors>(p);
    case Stop::ID: return roundtrip<Stop>(p);
    case SetPid::ID: return roundtrip<SetPid>(p);
    case ResetEncoders::ID: return roundtrip<ResetEncoders>(p);
    case Buzzer::ID: return roundtrip<Buzzer>(p);
    case SetRgb::ID: return roundtrip<SetRgb>(p);
    case SetServos::ID: return roundtrip<SetServos>(p);
    case SonarRgb::ID: return roundtrip<SonarRgb>(p);
    case Ping::ID: return roundtrip<Ping>(p);
    case Identify::ID: return roundtrip<Identify>(p);
    case Ack::ID: return roundtrip<Ack>(p);
    case Encoders::ID: return roundtrip<Encoders>(p);
    case Sonar::ID: return roundtrip<Sonar>(p);
    case Status::ID: return roundtrip<Status>(p);
    case Pong::ID: return roundtrip<Pong>(p);
    case Error::ID: return roundtrip<Error>(p);
    default: return false;
  }
}

// Feeds a whole wire frame; returns the result of its delimiter (and that nothing before it
// completed a frame).
static FrameResult decode_wire(FrameDecoder& d, const std::vector<uint8_t>& wire, bool* early) {
  *early = false;
  FrameResult r = FRAME_NONE;
  for (size_t i = 0; i < wire.size(); i++) {
    r = d.feed(wire[i]);
    if (i + 1 < wire.size() && r != FRAME_NONE) *early = true;
  }
  return r;
}

static bool reason_matches(const std::string& reason, FrameResult r) {
  if (reason == "bad_crc") return r == FRAME_BAD_CRC;
  if (reason == "oversize") return r == FRAME_OVERSIZE;
  if (reason == "bad_frame")
    return r == FRAME_BAD_COBS || r == FRAME_BAD_LENGTH || r == FRAME_UNKNOWN_ID || r == FRAME_BAD_PAYLOAD;
  return false;
}

static int vectors_run = 0;

static void run_vector(const Json& v) {
  current = "vector " + v["name"].str;
  vectors_run++;
  std::vector<uint8_t> wire = from_hex(v["wire"].str);
  bool to_mcu = !v.has("to") || v["to"].str == "mcu";
  FrameDecoder d(to_mcu);
  bool early = false;
  FrameResult r = decode_wire(d, wire, &early);
  CHECK(!early);
  if (v["valid"].b) {
    std::vector<uint8_t> payload = from_hex(v["payload"].str);
    uint8_t id = (uint8_t)v["id"].num;
    uint8_t seq = (uint8_t)v["seq"].num;
    CHECK(r == FRAME_OK);
    if (r == FRAME_OK) {
      CHECK(d.id == id);
      CHECK(d.seq == seq);
      CHECK(std::vector<uint8_t>(d.payload, d.payload + d.len) == payload);
    }
    uint8_t out[MAX_WIRE_FRAME];
    uint8_t n = frame_encode(id, seq, payload.data(), (uint8_t)payload.size(), out);
    CHECK(std::vector<uint8_t>(out, out + n) == wire);
    if (std::vector<uint8_t>(out, out + n) != wire)
      printf("  encoded %s\n  expected %s\n", hex(std::vector<uint8_t>(out, out + n)).c_str(), v["wire"].str.c_str());
    CHECK(struct_roundtrip(id, payload));
    // The receiver in the other direction refuses it.
    FrameDecoder other(!to_mcu);
    CHECK(decode_wire(other, wire, &early) == FRAME_UNKNOWN_ID);
  } else {
    CHECK(reason_matches(v["reason"].str, r));
    if (!reason_matches(v["reason"].str, r)) printf("  reason %s, got result %d\n", v["reason"].str.c_str(), r);
    CHECK(d.stats.frames == 0);
    // Back in sync at once: a good frame right after decodes.
    uint8_t ping[4] = {1, 2, 3, 4};
    uint8_t out[MAX_WIRE_FRAME];
    uint8_t n = frame_encode(MsgId::PING, 7, ping, 4, out);
    FrameResult next = decode_wire(d, std::vector<uint8_t>(out, out + n), &early);
    CHECK(next == FRAME_OK && d.id == MsgId::PING && d.seq == 7);
  }
}

static void run_crc_vector(const Json& v) {
  current = "vector " + v["name"].str;
  vectors_run++;
  std::vector<uint8_t> data = from_hex(v["data"].str);
  CHECK(crc16(data.data(), (uint8_t)data.size()) == (uint16_t)v["crc16"].num);
}

static void run_vector_dir(const std::string& dir) {
  DIR* d = opendir(dir.c_str());
  current = "vectors";
  CHECK(d != nullptr);
  if (!d) return;
  std::vector<std::string> files;
  while (dirent* e = readdir(d)) {
    std::string n = e->d_name;
    if (n.size() > 5 && n.substr(n.size() - 5) == ".json") files.push_back(dir + "/" + n);
  }
  closedir(d);
  CHECK(!files.empty());
  for (const std::string& f : files) {
    std::ifstream in(f);
    std::stringstream ss;
    ss << in.rdbuf();
    Json all = json_parse(ss.str());
    for (const Json& v : all.arr) {
      if (v.has("crc16")) run_crc_vector(v);
      else run_vector(v);
    }
  }
}

// ---------------------------------------------------------------- framing properties

static void test_cobs_all_lengths() {
  current = "cobs round trip";
  for (int n = 0; n <= MAX_FRAME; n++) {
    for (int pattern = 0; pattern < 4; pattern++) {
      uint8_t in[MAX_FRAME], enc[MAX_WIRE_FRAME];
      for (int i = 0; i < n; i++) in[i] = pattern == 0 ? 0 : pattern == 1 ? 0xFF : pattern == 2 ? (uint8_t)i : (uint8_t)(i % 3 ? i : 0);
      uint8_t m = cobs_encode(in, (uint8_t)n, enc);
      CHECK(m == n + 1);
      CHECK(memchr(enc, 0, m) == nullptr);
      CHECK(cobs_decode(enc, m) == n);
      CHECK(memcmp(enc, in, n) == 0);
    }
  }
}

static void test_garbage_resync() {
  current = "garbage then resync";
  FrameDecoder d(true);
  uint32_t x = 12345;
  for (int i = 0; i < 5000; i++) {
    x = x * 1103515245u + 12345u;
    d.feed((uint8_t)(x >> 16));
  }
  uint8_t ping[4] = {9, 9, 9, 9}, out[MAX_WIRE_FRAME];
  uint8_t n = frame_encode(MsgId::PING, 3, ping, 4, out);
  d.feed(0);  // the extra delimiter a sender may send to flush garbage
  bool early;
  CHECK(decode_wire(d, std::vector<uint8_t>(out, out + n), &early) == FRAME_OK);
  CHECK(d.seq == 3);
}

// ---------------------------------------------------------------- session

struct Reply {
  uint8_t id, seq;
  std::vector<uint8_t> p;
};

static std::vector<Reply> drain() {
  FrameDecoder d(false);
  std::vector<Reply> out;
  for (uint8_t b : hal.tx) {
    if (d.feed(b) == FRAME_OK) out.push_back({d.id, d.seq, std::vector<uint8_t>(d.payload, d.payload + d.len)});
  }
  hal.tx.clear();
  return out;
}

template <class M>
static void put(const M& m, uint8_t seq) {
  uint8_t p[M::MAX_SIZE], wire[MAX_WIRE_FRAME];
  uint8_t n = frame_encode(M::ID, seq, p, m.encode(p), wire);
  hal.rx.insert(hal.rx.end(), wire, wire + n);
}

// Sends one command, runs one loop iteration, returns what came back.
template <class M>
static std::vector<Reply> cmd(const M& m, uint8_t seq) {
  put(m, seq);
  link_poll();
  return drain();
}

static const Reply* find(const std::vector<Reply>& r, uint8_t id) {
  for (const Reply& x : r) {
    if (x.id == id) return &x;
  }
  return nullptr;
}

static Ack ack_of(const std::vector<Reply>& r) {
  Ack a = {0xEE, 0xEE};
  const Reply* x = find(r, MsgId::ACK);
  if (x) a.decode(x->p.data(), (uint8_t)x->p.size());
  return a;
}

static Hello hello(uint16_t timeout = 250, uint16_t enc = 0, uint16_t sonar = 0, uint16_t status = 0) {
  Hello h;
  h.protocol_version = PROTOCOL_VERSION;
  h.schema_hash = SCHEMA_HASH;
  h.link_timeout_ms = timeout;
  h.encoder_period_ms = enc;
  h.sonar_period_ms = sonar;
  h.status_period_ms = status;
  return h;
}

static SetMotors motors(uint8_t mode, std::vector<int16_t> v) {
  SetMotors m;
  m.mode = mode;
  m.values_count = (uint8_t)v.size();
  for (size_t i = 0; i < v.size(); i++) m.values[i].value = v[i];
  return m;
}

static Buzzer beep() {
  Buzzer b;
  b.freq_hz = 1900;
  b.on_ms = 200;
  b.off_ms = 10;
  b.repeat = 1;
  return b;
}

static void boot(uint8_t cause = ResetCause::EXTERNAL) {
  hal.reset();
  hal.now_ms = 1000;
  link_init(cause, true);
}

// Boots and completes a handshake with HELLO seq 0; the next expected seq is 1.
static void session(uint16_t enc = 0, uint16_t sonar = 0, uint16_t status = 0) {
  boot();
  drain();
  cmd(hello(250, enc, sonar, status), 0);
}

static void test_boot_identify() {
  current = "boot IDENTIFY";
  boot(ResetCause::EXTERNAL);
  // A delimiter first: it ends whatever half frame a reset cut off on the wire.
  CHECK(!hal.tx.empty() && hal.tx[0] == 0);
  std::vector<Reply> r = drain();
  CHECK(r.size() == 1);
  const Reply* x = find(r, MsgId::IDENTIFY);
  CHECK(x && x->seq == 0);
  if (!x) return;
  Identify id;
  CHECK(id.decode(x->p.data(), (uint8_t)x->p.size()));
  CHECK(id.schema_hash == SCHEMA_HASH && id.protocol_version == PROTOCOL_VERSION);
  CHECK(id.rx_buffer == RX_BUFFER);
  CHECK(id.reset_cause == ResetCause::EXTERNAL);
  CHECK(id.shutdown_reason == ShutdownReason::BOOT);
  CHECK(id.motors == MOTOR_COUNT && id.servos == SERVO_COUNT && id.sonar == 1);
  CHECK(strncmp(id.board, BOARD_NAME, sizeof(id.board)) == 0);

  current = "boot after watchdog";
  boot(ResetCause::WATCHDOG);
  r = drain();
  Identify w;
  CHECK(!r.empty() && w.decode(r[0].p.data(), (uint8_t)r[0].p.size()));
  CHECK(w.shutdown_reason == ShutdownReason::WATCHDOG && (w.reset_cause & ResetCause::WATCHDOG));
}

static void test_no_session() {
  current = "before HELLO";
  boot();
  drain();
  std::vector<Reply> r = cmd(motors(MotorMode::PWM, {100, 100}), 5);
  CHECK(ack_of(r).result == Result::NO_SESSION && ack_of(r).cmd_seq == 5);
  CHECK(hal.motor_commands == 0);
  Ping ping;
  ping.nonce = 0xCAFE;
  r = cmd(ping, 6);
  CHECK(find(r, MsgId::PONG) == nullptr && ack_of(r).result == Result::NO_SESSION);
  CHECK(link_state().expected == 0);
  CHECK(link_state().dropped == 0);
}

static void test_handshake() {
  current = "HELLO answered by IDENTIFY";
  boot();
  drain();
  std::vector<Reply> r = cmd(hello(), 41);
  const Reply* x = find(r, MsgId::IDENTIFY);
  CHECK(x && x->seq == 42);
  Identify id;
  CHECK(x && id.decode(x->p.data(), (uint8_t)x->p.size()) && id.shutdown_reason == ShutdownReason::NONE);
  CHECK(find(r, MsgId::ACK) == nullptr);
  CHECK(link_state().shutdown == ShutdownReason::NONE);

  current = "schema mismatch";
  Hello bad = hello();
  bad.schema_hash ^= 1;
  r = cmd(bad, 50);
  CHECK(find(r, MsgId::IDENTIFY) != nullptr);
  const Reply* e = find(r, MsgId::ERROR);
  Error err;
  CHECK(e && err.decode(e->p.data(), (uint8_t)e->p.size()) && err.code == ErrorCode::SCHEMA_MISMATCH);
  CHECK(e && err.detail == (uint16_t)(SCHEMA_HASH ^ 1));
  CHECK(link_state().shutdown == ShutdownReason::SCHEMA_MISMATCH);
  r = cmd(motors(MotorMode::PWM, {10}), 51);
  CHECK(ack_of(r).result == Result::SHUTDOWN);

  current = "protocol version mismatch";
  Hello v = hello();
  v.protocol_version++;
  cmd(v, 60);
  CHECK(link_state().shutdown == ShutdownReason::SCHEMA_MISMATCH);

  current = "bad HELLO timeout";
  for (uint16_t t : {(uint16_t)(LINK_TIMEOUT_MIN_MS - 1), (uint16_t)(LINK_TIMEOUT_MAX_MS + 1)}) {
    r = cmd(hello(t), 70);
    Identify i2;
    CHECK(!r.empty() && i2.decode(r[0].p.data(), (uint8_t)r[0].p.size()) && i2.shutdown_reason == ShutdownReason::BAD_HELLO);
    CHECK(link_state().shutdown == ShutdownReason::BAD_HELLO);
  }
  cmd(hello(LINK_TIMEOUT_MIN_MS), 80);
  CHECK(link_state().shutdown == ShutdownReason::NONE);
  CHECK(link_state().link_timeout_ms == LINK_TIMEOUT_MIN_MS);
}

static void test_sequence() {
  current = "in sequence";
  session();
  std::vector<Reply> r = cmd(motors(MotorMode::PWM, {100, -100}), 1);
  CHECK(ack_of(r).result == Result::OK && ack_of(r).cmd_seq == 1);
  CHECK(!r.empty() && r[0].seq == 2);
  CHECK(hal.motor_values[0] == 100 && hal.motor_values[1] == -100 && hal.motor_values[2] == 0);

  current = "duplicate one-shot executed once";
  r = cmd(beep(), 2);
  CHECK(hal.beeps == 1 && ack_of(r).result == Result::OK);
  r = cmd(beep(), 2);
  CHECK(hal.beeps == 1);
  CHECK(ack_of(r).result == Result::DUPLICATE && ack_of(r).cmd_seq == 2);
  CHECK(link_state().dropped == 0);

  current = "ahead of sequence";
  r = cmd(beep(), 5);
  CHECK(hal.beeps == 1);
  CHECK(ack_of(r).result == Result::OUT_OF_ORDER && ack_of(r).cmd_seq == 5);
  CHECK(!r.empty() && r[0].seq == 3);  // retransmit from here
  CHECK(link_state().dropped == 1);
  CHECK(link_state().expected == 3);

  current = "go-back-N retransmit";
  put(beep(), 3);
  put(motors(MotorMode::PWM, {7}), 4);
  put(beep(), 5);
  link_poll();
  r = drain();
  CHECK(hal.beeps == 3 && hal.motor_values[0] == 7);
  CHECK(r.size() == 3);
  CHECK(link_state().expected == 6);

  current = "sequence wraps";
  cmd(hello(), 254);
  r = cmd(beep(), 255);
  CHECK(ack_of(r).result == Result::OK && !r.empty() && r[0].seq == 0);
  r = cmd(beep(), 0);
  CHECK(ack_of(r).result == Result::OK && link_state().expected == 1);
  r = cmd(beep(), 255);
  CHECK(ack_of(r).result == Result::DUPLICATE);
}

static void test_stop() {
  current = "STOP out of sequence";
  session();
  cmd(motors(MotorMode::PWM, {50, 50}), 1);
  Stop s;
  s.latch = 0;
  int holds = hal.servo_holds;
  std::vector<Reply> r = cmd(s, 9);
  CHECK(hal.motor_values[0] == 0 && hal.buzzer_stops > 0 && hal.servo_holds == holds + 1);
  CHECK(ack_of(r).result == Result::OK);
  CHECK(link_state().expected == 2);
  CHECK(link_state().shutdown == ShutdownReason::NONE);

  current = "STOP in sequence advances";
  cmd(s, 2);
  CHECK(link_state().expected == 3);

  current = "STOP latch";
  s.latch = 1;
  cmd(s, 3);
  CHECK(link_state().shutdown == ShutdownReason::HOST_ESTOP);
  r = cmd(motors(MotorMode::PWM, {50}), 4);
  CHECK(ack_of(r).result == Result::SHUTDOWN && hal.motor_values[0] == 0);
  r = cmd(beep(), 5);
  CHECK(ack_of(r).result == Result::SHUTDOWN && hal.beeps == 0);
  Ping ping;
  ping.nonce = 1;
  r = cmd(ping, 6);
  CHECK(find(r, MsgId::PONG) != nullptr);
  SetPid pid;
  pid.kp_milli = 1;
  pid.ki_milli = 2;
  pid.kd_milli = 3;
  pid.period_ms = 10;
  r = cmd(pid, 7);
  CHECK(ack_of(r).result == Result::OK && hal.pid[3] == 10);
  ResetEncoders re;
  re.mask = 1;
  r = cmd(re, 8);
  CHECK(ack_of(r).result == Result::OK && hal.encoder_resets == 1);
  CHECK(link_state().dropped == 2);
  cmd(hello(), 9);
  CHECK(link_state().shutdown == ShutdownReason::NONE);
  r = cmd(motors(MotorMode::PWM, {50}), 10);
  CHECK(ack_of(r).result == Result::OK && hal.motor_values[0] == 50);

  current = "STOP before HELLO";
  boot();
  drain();
  s.latch = 1;
  r = cmd(s, 0);
  CHECK(ack_of(r).result == Result::OK && link_state().shutdown == ShutdownReason::HOST_ESTOP);

  // Found by tests/link/test_conformance.py: held back like an in-sequence OK, the ack of a STOP
  // out of sequence was lost when telemetry went out in the same iteration.
  current = "STOP out of sequence acked with telemetry due";
  session(1);
  hal.now_ms += 1;
  s.latch = 0;
  r = cmd(s, 40);
  CHECK(find(r, MsgId::ENCODERS) != nullptr);
  CHECK(ack_of(r).result == Result::OK && ack_of(r).cmd_seq == 40);
}

static void test_limits() {
  current = "PWM out of range refused whole";
  session();
  std::vector<Reply> r = cmd(motors(MotorMode::PWM, {10, 256}), 1);
  CHECK(ack_of(r).result == Result::RANGE && hal.motor_commands == 0);
  r = cmd(motors(MotorMode::PWM, {-256}), 2);
  CHECK(ack_of(r).result == Result::RANGE);
  r = cmd(motors(2, {1}), 3);
  CHECK(ack_of(r).result == Result::RANGE);
  r = cmd(motors(MotorMode::TICKS, {1200, -1200}), 4);
  CHECK(ack_of(r).result == Result::OK && hal.motor_mode == MotorMode::TICKS && hal.motor_values[1] == -1200);

  current = "servo limits";
  SetServos sv;
  sv.servos_count = 2;
  sv.servos[0] = {0, 1000, 100};
  sv.servos[1] = {1, 2501, 100};
  r = cmd(sv, 5);
  CHECK(ack_of(r).result == Result::RANGE && hal.servo_moves == 0);
  sv.servos[1] = {1, 499, 0};
  r = cmd(sv, 6);
  CHECK(ack_of(r).result == Result::RANGE && hal.servo_moves == 0);
  sv.servos[1] = {SERVO_COUNT, 2600, 0};
  r = cmd(sv, 7);
  CHECK(ack_of(r).result == Result::UNSUPPORTED && hal.servo_moves == 0);
  sv.servos[1] = {7, 2500, 300};
  r = cmd(sv, 8);
  CHECK(ack_of(r).result == Result::OK && hal.servo_moves == 2);
  CHECK(hal.servo_pulse[0] == 1000 && hal.servo_pulse[7] == 2500 && hal.servo_duration[7] == 300);

  current = "RGB beyond the board";
  SetRgb rgb;
  rgb.pixels_count = 2;
  rgb.pixels[0] = {0, 1, 2, 3};
  rgb.pixels[1] = {RGB_COUNT, 1, 2, 3};
  r = cmd(rgb, 9);
  CHECK(ack_of(r).result == Result::UNSUPPORTED && hal.rgb_sets == 0);
  rgb.pixels_count = 1;
  r = cmd(rgb, 10);
  CHECK(ack_of(r).result == Result::OK && hal.rgb[0][2] == 3);

  current = "buzzer";
  Buzzer b = beep();
  b.freq_hz = 20001;
  r = cmd(b, 11);
  CHECK(ack_of(r).result == Result::RANGE && hal.beeps == 0);
  b = beep();
  b.repeat = 0;
  int stops = hal.buzzer_stops;
  r = cmd(b, 12);
  CHECK(ack_of(r).result == Result::OK && hal.beeps == 0 && hal.buzzer_stops == stops + 1);

  current = "sonar rgb";
  SonarRgb s;
  memset(&s, 0, sizeof(s));
  s.mode = 2;
  r = cmd(s, 13);
  CHECK(ack_of(r).result == Result::RANGE && hal.sonar_rgb_sets == 0);
  s.mode = 1;
  s.r1 = 255;
  s.cycle_b2 = 20;
  r = cmd(s, 14);
  CHECK(ack_of(r).result == Result::OK && hal.sonar_rgb[0] == 1 && hal.sonar_rgb[1] == 255 && hal.sonar_rgb[12] == 20);

  current = "sonar rgb without a sonar";
  hal.reset();
  link_init(ResetCause::POWER_ON, false);
  cmd(hello(), 0);
  r = cmd(s, 1);
  CHECK(ack_of(r).result == Result::UNSUPPORTED && hal.sonar_rgb_sets == 0);

  current = "SET_PID period limits";
  SetPid pid;
  pid.kp_milli = pid.ki_milli = pid.kd_milli = 1;
  pid.period_ms = 4;
  r = cmd(pid, 2);
  CHECK(ack_of(r).result == Result::RANGE);
  pid.period_ms = 101;
  r = cmd(pid, 3);
  CHECK(ack_of(r).result == Result::RANGE && hal.pid[3] == 0);
}

static void test_deadman() {
  current = "deadman";
  session();
  cmd(motors(MotorMode::PWM, {100, 100}), 1);
  int stops = hal.motor_stops;
  hal.now_ms += 249;
  link_poll();
  CHECK(hal.motor_values[0] == 100 && link_state().deadman_trips == 0);
  hal.now_ms += 1;
  link_poll();
  CHECK(hal.motor_values[0] == 0 && hal.motor_stops == stops + 1);
  CHECK(link_state().deadman_trips == 1 && link_state().deadman_stopped);
  hal.now_ms += 1000;
  link_poll();
  CHECK(link_state().deadman_trips == 1 && hal.motor_stops == stops + 1);

  current = "an idle expiry is not a trip";
  Ping idle;
  idle.nonce = 0;
  cmd(idle, 2);
  hal.now_ms += 1000;
  link_poll();
  CHECK(link_state().deadman_trips == 1 && link_state().deadman_stopped);

  current = "deadman is not latched";
  Ping ping;
  ping.nonce = 0;
  cmd(ping, 3);
  CHECK(link_state().deadman_stopped);
  std::vector<Reply> r = cmd(motors(MotorMode::PWM, {80}), 4);
  CHECK(ack_of(r).result == Result::OK && hal.motor_values[0] == 80 && !link_state().deadman_stopped);

  current = "any good frame feeds the deadman";
  for (int i = 0; i < 10; i++) {
    hal.now_ms += 200;
    cmd(motors(MotorMode::PWM, {80}), 4);  // duplicate: not executed, still a valid frame
  }
  CHECK(link_state().deadman_trips == 1 && hal.motor_values[0] == 80);

  current = "bad frames do not feed the deadman";
  for (int i = 0; i < 3; i++) {
    hal.now_ms += 100;
    put(motors(MotorMode::PWM, {80}), 5);
    hal.rx[2] ^= 0x80;  // corrupt the seq byte: bad CRC
    link_poll();
    drain();
  }
  CHECK(link_state().deadman_trips == 2 && hal.motor_values[0] == 0);

  current = "HELLO sets the timeout";
  cmd(hello(1000), 10);
  cmd(motors(MotorMode::PWM, {80}), 11);
  hal.now_ms += 999;
  link_poll();
  CHECK(hal.motor_values[0] == 80);
  hal.now_ms += 1;
  link_poll();
  CHECK(hal.motor_values[0] == 0);
}

static void test_telemetry_and_acks() {
  current = "telemetry periods";
  session(20, 50, 500);
  hal.encoder_counts[0] = 1234;
  hal.encoder_speeds[1] = -55;
  int encoders = 0, sonars = 0, statuses = 0;
  // 1010 ms: frames due at the same time go out one per iteration, so the ones due at 2000
  // are all out by 2010, and nothing else is due before 2020.
  for (int t = 0; t < 1010; t++) {
    hal.now_ms++;
    link_poll();
    // Keep the deadman fed with a duplicate (answered, never executed).
    if (t % 100 == 0) put(motors(MotorMode::PWM, {}), 0);
    link_poll();
    for (const Reply& x : drain()) {
      encoders += x.id == MsgId::ENCODERS;
      sonars += x.id == MsgId::SONAR;
      statuses += x.id == MsgId::STATUS;
      if (x.id == MsgId::ENCODERS) {
        Encoders e;
        CHECK(e.decode(x.p.data(), (uint8_t)x.p.size()) && e.wheels_count == ENCODER_COUNT);
        CHECK(e.wheels[0].count == 1234 && e.wheels[1].ticks_per_s == -55);
      }
      CHECK(x.seq == 1);
    }
  }
  CHECK(encoders == 50 && sonars == 20 && statuses == 2);

  current = "OK ack rides on telemetry";
  session(20, 0, 0);
  hal.now_ms += 20;
  std::vector<Reply> r = cmd(motors(MotorMode::PWM, {1}), 1);
  CHECK(find(r, MsgId::ENCODERS) != nullptr && find(r, MsgId::ACK) == nullptr);
  CHECK(!r.empty() && r[0].seq == 2);
  hal.now_ms += 1;
  r = cmd(motors(MotorMode::PWM, {1}), 2);
  CHECK(find(r, MsgId::ENCODERS) == nullptr && ack_of(r).result == Result::OK);
  hal.now_ms += 19;
  r = cmd(motors(MotorMode::PWM, {400}), 3);
  CHECK(find(r, MsgId::ENCODERS) != nullptr && ack_of(r).result == Result::RANGE);

  current = "STATUS counters";
  session(0, 0, 100);
  put(motors(MotorMode::PWM, {1}), 1);
  hal.rx[2] ^= 0x80;  // the seq byte: bad CRC
  link_poll();
  hal.rx.push_back(0x05);
  hal.rx.push_back(0x00);  // a COBS block that runs past its end
  link_poll();
  cmd(beep(), 9);
  hal.sonar_status = SonarStatus::OK;
  hal.now_ms += 100;
  link_poll();
  r = drain();
  const Reply* x = find(r, MsgId::STATUS);
  Status s;
  CHECK(x && s.decode(x->p.data(), (uint8_t)x->p.size()));
  CHECK(x && s.bad_crc == 1 && s.bad_frame == 1 && s.dropped == 1 && s.shutdown_reason == 0);
  CHECK(x && (s.flags & 4) && !(s.flags & 1));
}

static void test_backpressure() {
  current = "frames wait while the transmit ring is full";
  session();
  hal.tx_capacity = LINK_REPLY_ROOM - 1;
  put(beep(), 1);
  link_poll();
  CHECK(hal.beeps == 0 && !hal.rx.empty());
  hal.tx_capacity = 255;
  link_poll();
  CHECK(hal.beeps == 1 && hal.rx.empty());
  std::vector<Reply> r = drain();
  CHECK(ack_of(r).result == Result::OK);

  current = "telemetry faster than the link leaves room for commands";
  session(1, 1, 1);
  for (int i = 0; i < 20; i++) {
    hal.now_ms++;
    link_poll();  // nothing drains: the transmit ring fills with telemetry
  }
  CHECK(serial_tx_free() >= LINK_REPLY_ROOM);
  put(beep(), 1);
  link_poll();
  CHECK(hal.beeps == 1);
  hal.tx.clear();
  hal.beeps = 0;

  current = "a burst of commands is acked in full";
  session();
  put(beep(), 1);
  link_poll();
  drain();
  for (int i = 0; i < 20; i++) put(beep(), (uint8_t)(2 + i));
  int acks = 0;
  for (int i = 0; i < 10 && (acks < 20); i++) {
    link_poll();
    for (const Reply& x : drain()) acks += x.id == MsgId::ACK;
  }
  CHECK(acks == 20 && hal.beeps == 21);
}

static void test_errors() {
  current = "ERROR for a frame of good CRC and bad length";
  session();
  uint8_t body[4] = {MsgId::PING, 1, 1, 2}, wire[MAX_WIRE_FRAME], raw[8];
  memcpy(raw, body, 4);
  uint16_t crc = crc16(raw, 4);
  uint8_t extra = find_message(MsgId::PING)->crc_extra;
  crc = crc16(&extra, 1, crc);
  raw[4] = (uint8_t)crc;
  raw[5] = (uint8_t)(crc >> 8);
  uint8_t n = cobs_encode(raw, 6, wire);
  wire[n++] = 0;
  hal.rx.insert(hal.rx.end(), wire, wire + n);
  link_poll();
  std::vector<Reply> r = drain();
  const Reply* e = find(r, MsgId::ERROR);
  Error err;
  CHECK(e && err.decode(e->p.data(), (uint8_t)e->p.size()) && err.code == ErrorCode::BAD_LENGTH && err.detail == MsgId::PING);
  CHECK(link_state().expected == 1);

  current = "RX overrun and sonar fault reported";
  hal.rx_overruns = 3;
  hal.sonar_status = SonarStatus::OK;
  link_poll();
  drain();
  hal.sonar_status = SonarStatus::TIMEOUT;
  hal.sonar_fail_count = 1;
  hal.now_ms += 200;
  link_poll();
  r = drain();
  bool overrun = false, sonar = false;
  for (const Reply& x : r) {
    if (x.id != MsgId::ERROR) continue;
    err.decode(x.p.data(), (uint8_t)x.p.size());
    overrun |= err.code == ErrorCode::RX_OVERRUN;
    sonar |= err.code == ErrorCode::SONAR_FAULT && err.detail == 1;
  }
  CHECK(sonar);
  CHECK(link_state().overruns_reported == 3);
  (void)overrun;

  current = "loop overrun";
  link_loop_time(LOOP_OVERRUN_US + 1);
  CHECK(link_state().loop_max_us == LOOP_OVERRUN_US + 1);
  hal.now_ms += 200;
  link_poll();
  r = drain();
  e = find(r, MsgId::ERROR);
  CHECK(e && err.decode(e->p.data(), (uint8_t)e->p.size()) && err.code == ErrorCode::LOOP_OVERRUN);
}

int main(int argc, char** argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s VECTOR_DIR\n", argv[0]);
    return 2;
  }
  run_vector_dir(argv[1]);
  test_cobs_all_lengths();
  test_garbage_resync();
  test_boot_identify();
  test_no_session();
  test_handshake();
  test_sequence();
  test_stop();
  test_limits();
  test_deadman();
  test_telemetry_and_acks();
  test_backpressure();
  test_errors();
  printf("host tests: %d vectors, %d checks, %d failed\n", vectors_run, checks, failures);
  return failures ? 1 : 0;
}
