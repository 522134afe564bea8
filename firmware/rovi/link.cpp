// link.cpp: the session of the rovi link, exactly as protocol/PROTOCOL.md describes it.
//
// Choices where PROTOCOL.md is silent (the firmware is the reference for the emulator):
// * Before the first HELLO there is no sequence: STOP is executed and every other command
//   (PING too) is refused with ACK NO_SESSION, none of them moving `expected` (0).
// * STOP accepts any latch value; non-zero latches (safety first, it is never refused). Out of
//   sequence or before HELLO its OK is always sent as an ACK (no later seq covers it).
// * SET_MOTORS: channels not in the list are set to 0 (a setpoint is the whole state).
// * RESET_ENCODERS ignores mask bits beyond the board's encoders (it moves nothing).
// * A refused command (SHUTDOWN, RANGE, UNSUPPORTED) counts in `dropped`, as does a frame ahead
//   of sequence; a duplicate does not (it was executed once), nor anything before the first
//   HELLO (there is no session to count for).
// * Every HELLO stops the motors: a new session starts from rest. A refused HELLO (schema
//   mismatch, bad link timeout) also turns telemetry off.
// * STATUS flags bit2 ("sonar ok") is the status of the latest sonar reading.
// * A deadman expiry always sets STATUS flag bit0 but counts in `deadman_trips` only when it
//   stopped a motor that was running (an idle host is not a fault).
// * Refusal order: a channel the board lacks (UNSUPPORTED) before a value out of range (RANGE).
//   SONAR_RGB is UNSUPPORTED when no sonar answered at boot.
#include "link.h"
#include "board.h"
#include "hal.h"

using namespace rovi;

namespace {

enum Telemetry : uint8_t { T_ENCODERS = 0, T_SONAR, T_STATUS, T_COUNT };
constexpr uint8_t ACK_WIRE_BYTES = Ack::FIXED_SIZE + 6;

LinkState st;
FrameDecoder decoder(true);

bool send(uint8_t id, const uint8_t* payload, uint8_t len) {
  uint8_t wire[MAX_WIRE_FRAME];
  uint8_t n = frame_encode(id, st.expected, payload, len, wire);
  if (!n || serial_tx_free() < n) return false;
  serial_write(wire, n);
  return true;
}

template <class M>
bool send_msg(const M& m) {
  uint8_t p[M::MAX_SIZE > 0 ? M::MAX_SIZE : 1];
  uint8_t n = m.encode(p);
  return send(M::ID, p, n);
}

void send_ack(uint8_t cmd_seq, uint8_t result) {
  Ack a;
  a.cmd_seq = cmd_seq;
  a.result = result;
  send_msg(a);
}

// OK acks wait for the end of the iteration: a telemetry frame's seq acks them for free.
void ack(uint8_t cmd_seq, uint8_t result) {
  if (result != Result::OK) {
    saturating_inc(st.dropped);
    send_ack(cmd_seq, result);
    return;
  }
  if (st.pending_count == LINK_PENDING_ACKS) {
    for (uint8_t i = 0; i < st.pending_count; i++) send_ack(st.pending_acks[i], Result::OK);
    st.pending_count = 0;
  }
  st.pending_acks[st.pending_count++] = cmd_seq;
}

void send_error(uint8_t code, uint16_t detail, bool rate_limited = true) {
  if (!st.session) return;
  uint32_t now = hal_millis();
  uint8_t slot = code & 7;
  if (rate_limited && st.error_ms[slot] && now - st.error_ms[slot] < LINK_ERROR_INTERVAL_MS) return;
  st.error_ms[slot] = now ? now : 1;
  Error e;
  e.code = code;
  e.detail = detail;
  send_msg(e);
}

void send_identify() {
  Identify m;
  m.protocol_version = PROTOCOL_VERSION;
  m.schema_hash = SCHEMA_HASH;
  m.fw_major = FW_MAJOR;
  m.fw_minor = FW_MINOR;
  m.fw_patch = FW_PATCH;
  memset(m.board, 0, sizeof(m.board));
  strncpy(m.board, BOARD_NAME, sizeof(m.board));
  m.motors = MOTOR_COUNT;
  m.encoders = ENCODER_COUNT;
  m.servos = SERVO_COUNT;
  m.rgb = RGB_COUNT;
  m.sonar = st.sonar_present ? 1 : 0;
  m.rx_buffer = RX_BUFFER;
  m.reset_cause = st.reset_cause;
  m.shutdown_reason = st.shutdown;
  send_msg(m);
}

void all_stop() {
  motors_stop();
  buzzer_stop();
  servos_hold();
}

void on_hello(uint8_t seq, const uint8_t* p, uint8_t len) {
  Hello h;
  h.decode(p, len);
  st.session = true;
  st.expected = (uint8_t)(seq + 1);
  st.pending_count = 0;
  st.deadman_stopped = false;
  motors_stop();
  for (uint8_t i = 0; i < T_COUNT; i++) st.period_ms[i] = 0;
  if (h.protocol_version != PROTOCOL_VERSION || h.schema_hash != SCHEMA_HASH) {
    st.shutdown = ShutdownReason::SCHEMA_MISMATCH;
    send_identify();
    send_error(ErrorCode::SCHEMA_MISMATCH, (uint16_t)h.schema_hash, false);
    return;
  }
  if (h.link_timeout_ms < LINK_TIMEOUT_MIN_MS || h.link_timeout_ms > LINK_TIMEOUT_MAX_MS) {
    st.shutdown = ShutdownReason::BAD_HELLO;
    send_identify();
    return;
  }
  st.shutdown = ShutdownReason::NONE;
  st.link_timeout_ms = h.link_timeout_ms;
  st.period_ms[T_ENCODERS] = h.encoder_period_ms;
  st.period_ms[T_SONAR] = h.sonar_period_ms;
  st.period_ms[T_STATUS] = h.status_period_ms;
  uint32_t now = hal_millis();
  for (uint8_t i = 0; i < T_COUNT; i++) st.due_ms[i] = now + st.period_ms[i];
  send_identify();
}

uint8_t on_set_motors(const uint8_t* p, uint8_t len) {
  SetMotors m;
  m.decode(p, len);
  if (m.values_count > MOTOR_COUNT) return Result::UNSUPPORTED;
  if (m.mode != MotorMode::PWM && m.mode != MotorMode::TICKS) return Result::RANGE;
  int16_t values[MAX_MOTORS];
  for (uint8_t i = 0; i < MAX_MOTORS; i++) values[i] = 0;
  for (uint8_t i = 0; i < m.values_count; i++) {
    int16_t v = m.values[i].value;
    if (m.mode == MotorMode::PWM && (v > (int16_t)PWM_MAX || v < -(int16_t)PWM_MAX)) return Result::RANGE;
    values[i] = v;
  }
  motors_command(m.mode, values, MOTOR_COUNT);
  st.deadman_stopped = false;
  return Result::OK;
}

uint8_t on_set_pid(const uint8_t* p, uint8_t len) {
  SetPid m;
  m.decode(p, len);
  if (m.period_ms < SetPid::PERIOD_MS_MIN || m.period_ms > SetPid::PERIOD_MS_MAX) return Result::RANGE;
  motors_set_pid(m.kp_milli, m.ki_milli, m.kd_milli, m.period_ms);
  return Result::OK;
}

uint8_t on_buzzer(const uint8_t* p, uint8_t len) {
  Buzzer m;
  m.decode(p, len);
  if (m.freq_hz > Buzzer::FREQ_HZ_MAX) return Result::RANGE;
  if (m.freq_hz == 0 || m.repeat == 0) {
    buzzer_stop();
  } else {
    buzzer_play(m.freq_hz, m.on_ms, m.off_ms, m.repeat);
  }
  return Result::OK;
}

uint8_t on_set_rgb(const uint8_t* p, uint8_t len) {
  SetRgb m;
  m.decode(p, len);
  for (uint8_t i = 0; i < m.pixels_count; i++) {
    if (m.pixels[i].index >= RGB_COUNT) return Result::UNSUPPORTED;
  }
  for (uint8_t i = 0; i < m.pixels_count; i++) rgb_set(m.pixels[i].index, m.pixels[i].r, m.pixels[i].g, m.pixels[i].b);
  return Result::OK;
}

uint8_t on_set_servos(const uint8_t* p, uint8_t len) {
  SetServos m;
  m.decode(p, len);
  for (uint8_t i = 0; i < m.servos_count; i++) {
    if (m.servos[i].id >= SERVO_COUNT) return Result::UNSUPPORTED;
  }
  for (uint8_t i = 0; i < m.servos_count; i++) {
    if (m.servos[i].pulse_us < SERVO_MIN_US || m.servos[i].pulse_us > SERVO_MAX_US) return Result::RANGE;
  }
  for (uint8_t i = 0; i < m.servos_count; i++) servos_move(m.servos[i].id, m.servos[i].pulse_us, m.servos[i].duration_ms);
  return Result::OK;
}

uint8_t on_sonar_rgb(const uint8_t* p, uint8_t len) {
  SonarRgb m;
  m.decode(p, len);
  if (m.mode > SonarRgb::MODE_MAX) return Result::RANGE;
  if (!st.sonar_present) return Result::UNSUPPORTED;
  // The payload is the register block 0x02..0x0E in order.
  sonar_set_rgb(p);
  return Result::OK;
}

void send_pong(const uint8_t* p, uint8_t len) {
  Ping ping;
  ping.decode(p, len);
  Pong m;
  m.nonce = ping.nonce;
  m.t_us = hal_micros();
  send_msg(m);
}

// Executes one in-sequence command; returns its ACK result.
uint8_t execute(uint8_t id, const uint8_t* p, uint8_t len) {
  if (st.shutdown != ShutdownReason::NONE && is_actuation(id)) return Result::SHUTDOWN;
  switch (id) {
    case MsgId::SET_MOTORS: return on_set_motors(p, len);
    case MsgId::SET_PID: return on_set_pid(p, len);
    case MsgId::RESET_ENCODERS: {
      ResetEncoders m;
      m.decode(p, len);
      encoders_reset(m.mask);
      return Result::OK;
    }
    case MsgId::BUZZER: return on_buzzer(p, len);
    case MsgId::SET_RGB: return on_set_rgb(p, len);
    case MsgId::SET_SERVOS: return on_set_servos(p, len);
    case MsgId::SONAR_RGB: return on_sonar_rgb(p, len);
    default: return Result::UNSUPPORTED;
  }
}

void on_frame(uint32_t now) {
  const uint8_t id = decoder.id;
  const uint8_t seq = decoder.seq;
  const uint8_t* p = decoder.payload;
  const uint8_t len = decoder.len;
  st.last_rx_ms = now;
  st.deadman_armed = true;

  if (id == MsgId::HELLO) {
    on_hello(seq, p, len);
    return;
  }
  if (id == MsgId::STOP) {
    Stop m;
    m.decode(p, len);
    all_stop();
    if (m.latch) st.shutdown = ShutdownReason::HOST_ESTOP;
    // Only an in-sequence STOP is covered by a later frame's cumulative seq; one out of sequence
    // (or before HELLO) held back as a pending OK would never be acked when telemetry took its place.
    if (st.session && seq == st.expected) {
      st.expected++;
      ack(seq, Result::OK);
    } else {
      send_ack(seq, Result::OK);
    }
    return;
  }
  if (!st.session) {
    send_ack(seq, Result::NO_SESSION);
    return;
  }
  uint8_t behind = (uint8_t)(st.expected - seq);
  if (behind >= 1 && behind <= 128) {
    send_ack(seq, Result::DUPLICATE);
    return;
  }
  if (behind != 0) {
    ack(seq, Result::OUT_OF_ORDER);
    return;
  }
  st.expected++;
  if (id == MsgId::PING) {
    send_pong(p, len);
    return;
  }
  ack(seq, execute(id, p, len));
}

void check_deadman(uint32_t now) {
  if (!st.session || !st.deadman_armed) return;
  if (now - st.last_rx_ms < st.link_timeout_ms) return;
  st.deadman_armed = false;
  st.deadman_stopped = true;
  if (motors_active()) saturating_inc(st.deadman_trips);
  motors_stop();
}

uint16_t bad_frames() {
  const FrameStats& s = decoder.stats;
  uint32_t n = (uint32_t)s.bad_cobs + s.bad_length + s.unknown_id + s.oversize;
  return n > 0xFFFF ? 0xFFFF : (uint16_t)n;
}

bool send_telemetry(uint8_t which, uint32_t now) {
  if (which == T_ENCODERS) {
    Encoders m;
    int32_t counts[ENCODER_COUNT];
    int16_t tps[ENCODER_COUNT];
    m.t_us = encoders_sample(counts, tps);
    m.wheels_count = ENCODER_COUNT;
    for (uint8_t i = 0; i < ENCODER_COUNT; i++) {
      m.wheels[i].count = counts[i];
      m.wheels[i].ticks_per_s = tps[i];
    }
    return send_msg(m);
  }
  if (which == T_SONAR) {
    Sonar m;
    m.status = sonar_latest(&m.t_ms, &m.mm);
    return send_msg(m);
  }
  Status m;
  m.uptime_ms = now;
  m.bad_crc = decoder.stats.bad_crc;
  m.bad_frame = bad_frames();
  m.rx_overruns = serial_rx_overruns();
  m.dropped = st.dropped;
  m.deadman_trips = st.deadman_trips;
  m.shutdown_reason = st.shutdown;
  uint32_t t;
  uint16_t mm;
  m.flags = (uint8_t)((st.deadman_stopped ? StatusFlag::DEADMAN_STOPPED : 0) |
                      (motors_active() ? StatusFlag::ACTUATING : 0) |
                      (sonar_latest(&t, &mm) == SonarStatus::OK ? StatusFlag::SONAR_OK : 0));
  m.loop_max_us = st.loop_max_us;
  if (!send_msg(m)) return false;
  st.loop_max_us = 0;
  return true;
}

void check_errors() {
  uint16_t overruns = serial_rx_overruns();
  if (overruns != st.overruns_reported) {
    st.overruns_reported = overruns;
    send_error(ErrorCode::RX_OVERRUN, overruns);
  }
  if (st.loop_overrun_us) {
    send_error(ErrorCode::LOOP_OVERRUN, st.loop_overrun_us > 0xFFFF ? 0xFFFF : (uint16_t)st.loop_overrun_us);
    st.loop_overrun_us = 0;
  }
  uint32_t t;
  uint16_t mm;
  uint8_t status = sonar_latest(&t, &mm);
  if (status != st.sonar_status) {
    // ABSENT/TIMEOUT are faults of the bus; OUT_OF_RANGE is a reading, not a fault.
    if (status == SonarStatus::ABSENT || status == SonarStatus::TIMEOUT) send_error(ErrorCode::SONAR_FAULT, sonar_failures());
    st.sonar_status = status;
  }
}

}  // namespace

void link_init(uint8_t reset_cause, bool sonar_present) {
  memset(&st, 0, sizeof(st));
  decoder = FrameDecoder(true);
  st.reset_cause = reset_cause;
  st.sonar_present = sonar_present;
  st.shutdown = (reset_cause & ResetCause::WATCHDOG) ? ShutdownReason::WATCHDOG : ShutdownReason::BOOT;
  st.link_timeout_ms = LINK_TIMEOUT_MS;
  st.sonar_status = sonar_present ? SonarStatus::OK : SonarStatus::ABSENT;
  // A reset can cut an outgoing frame in half; without a delimiter first, the host would
  // decode that half and the boot IDENTIFY as one bad frame and miss the reset.
  const uint8_t delimiter = 0;
  serial_write(&delimiter, 1);
  send_identify();
}

void link_poll() {
  uint32_t now = hal_millis();
  while (serial_tx_free() >= LINK_REPLY_ROOM + (uint16_t)st.pending_count * ACK_WIRE_BYTES) {
    int16_t c = serial_read();
    if (c < 0) break;
    FrameResult r = decoder.feed((uint8_t)c);
    if (r == FRAME_OK) {
      on_frame(now);
    } else if (r == FRAME_UNKNOWN_ID) {
      send_error(ErrorCode::UNKNOWN_MESSAGE, decoder.id);
    } else if (r == FRAME_BAD_PAYLOAD) {
      send_error(ErrorCode::BAD_LENGTH, decoder.id);
    }
  }
  check_deadman(now);
  check_errors();

  // At most one telemetry frame per iteration keeps the longest iteration short; another one
  // due at the same time goes out in the next iteration, microseconds later.
  bool telemetry_sent = false;
  for (uint8_t i = 0; i < T_COUNT && !telemetry_sent; i++) {
    if (!st.session || !st.period_ms[i] || (int32_t)(now - st.due_ms[i]) < 0) continue;
    // Telemetry never takes the room kept for answers, so a link too slow for the asked
    // telemetry rate still carries every command and its ACK.
    if (serial_tx_free() < LINK_REPLY_ROOM + MAX_WIRE_FRAME || !send_telemetry(i, now)) continue;
    telemetry_sent = true;
    st.due_ms[i] += st.period_ms[i];
    // After a stall, skip the missed periods instead of sending a burst.
    if ((int32_t)(now - st.due_ms[i]) >= 0) st.due_ms[i] = now + st.period_ms[i];
  }
  if (!telemetry_sent) {
    for (uint8_t i = 0; i < st.pending_count; i++) send_ack(st.pending_acks[i], Result::OK);
  }
  st.pending_count = 0;
}

void link_loop_time(uint32_t us) {
  uint16_t u = us > 0xFFFF ? 0xFFFF : (uint16_t)us;
  if (u > st.loop_max_us) st.loop_max_us = u;
  if (us > LOOP_OVERRUN_US) st.loop_overrun_us = us;
}

const LinkState& link_state() { return st; }
