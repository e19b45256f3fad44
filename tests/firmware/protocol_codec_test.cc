// Unit tests of the light protocol codec, host build of the same C sources as the firmware.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <random>
#include <vector>

#include "firmware/protocol/protocol.h"

namespace {

using Bytes = std::vector<uint8_t>;

Bytes Frame(const Bytes& packet) {
  uint8_t frame[PROTO_MAX_FRAME];
  const size_t n = proto_frame_encode(packet.data(), packet.size(), frame, sizeof frame);
  return Bytes(frame, frame + n);
}

// Feeds bytes to a fresh deframer; returns the results in order, packets in *packets.
struct DeframeLog {
  std::vector<proto_deframe_result_t> results;
  std::vector<Bytes> packets;
  std::vector<uint8_t> errors;
  std::vector<uint8_t> error_seqs;
};

DeframeLog Deframe(const Bytes& stream) {
  proto_deframer_t d;
  proto_deframer_init(&d);
  DeframeLog log;
  for (uint8_t b : stream) {
    uint8_t packet[PROTO_MAX_PACKET];
    uint8_t len = 0;
    const auto r = proto_deframer_push(&d, b, packet, &len);
    if (r == PROTO_DEFRAME_NONE) continue;
    log.results.push_back(r);
    if (r == PROTO_DEFRAME_PACKET) log.packets.emplace_back(packet, packet + len);
    if (r == PROTO_DEFRAME_ERROR) {
      log.errors.push_back(d.error);
      log.error_seqs.push_back(d.error_seq);
    }
  }
  return log;
}

Bytes RandomBytes(std::mt19937& rng, size_t n) {
  Bytes b(n);
  for (auto& x : b) x = static_cast<uint8_t>(rng());
  return b;
}

TEST(ProtocolCrc, MatchesCcittFalseCheckValue) {
  // The catalogue check value of CRC-16/CCITT-FALSE (a.k.a. CRC-16/IBM-3740) for "123456789".
  const char* text = "123456789";
  EXPECT_EQ(proto_crc16(reinterpret_cast<const uint8_t*>(text), 9), 0x29B1);
  EXPECT_EQ(proto_crc16(nullptr, 0), PROTO_CRC16_INIT);
}

TEST(ProtocolCobs, RoundTripsKnownVectors) {
  // Vectors from Cheshire & Baker's paper / the Wikipedia table.
  const std::vector<std::pair<Bytes, Bytes>> cases = {
      {{0x00}, {0x01, 0x01}},
      {{0x00, 0x00}, {0x01, 0x01, 0x01}},
      {{0x11, 0x22, 0x00, 0x33}, {0x03, 0x11, 0x22, 0x02, 0x33}},
      {{0x11, 0x22, 0x33, 0x44}, {0x05, 0x11, 0x22, 0x33, 0x44}},
      {{0x11, 0x00, 0x00, 0x00}, {0x02, 0x11, 0x01, 0x01, 0x01}},
  };
  for (const auto& [raw, encoded] : cases) {
    uint8_t out[600];
    const size_t n = proto_cobs_encode(raw.data(), raw.size(), out, sizeof out);
    EXPECT_EQ(Bytes(out, out + n), encoded);
    uint8_t back[600];
    const int m = proto_cobs_decode(encoded.data(), encoded.size(), back, sizeof back);
    ASSERT_EQ(m, static_cast<int>(raw.size()));
    EXPECT_EQ(Bytes(back, back + m), raw);
  }
}

TEST(ProtocolCobs, RoundTripsRandomDataOfEveryLengthWithoutZeros) {
  std::mt19937 rng(12345);  // seeded: reproducible
  for (size_t len = 0; len <= 600; ++len) {
    const Bytes raw = RandomBytes(rng, len);
    std::vector<uint8_t> enc(len + len / 254 + 2);
    const size_t n = proto_cobs_encode(raw.data(), raw.size(), enc.data(), enc.size());
    ASSERT_GT(n, 0u) << "len " << len;
    EXPECT_LE(n, len + len / 254 + 1) << "overhead bound, len " << len;
    for (size_t i = 0; i < n; ++i) ASSERT_NE(enc[i], 0) << "len " << len << " at " << i;
    std::vector<uint8_t> back(len + 1);
    const int m = proto_cobs_decode(enc.data(), n, back.data(), back.size());
    ASSERT_EQ(m, static_cast<int>(len));
    EXPECT_TRUE(std::equal(raw.begin(), raw.end(), back.begin())) << "len " << len;
  }
}

TEST(ProtocolCobs, RejectsInvalidEncodingsAndSmallBuffers) {
  uint8_t out[16];
  const Bytes with_zero = {0x03, 0x11, 0x00};
  EXPECT_EQ(proto_cobs_decode(with_zero.data(), with_zero.size(), out, sizeof out), -1);
  const Bytes runs_past_end = {0x05, 0x11, 0x22};
  EXPECT_EQ(proto_cobs_decode(runs_past_end.data(), runs_past_end.size(), out, sizeof out), -1);
  const Bytes raw = {1, 2, 3, 4, 5};
  EXPECT_EQ(proto_cobs_encode(raw.data(), raw.size(), out, 5), 0u);  // needs 6
  const Bytes enc = {0x06, 1, 2, 3, 4, 5};
  EXPECT_EQ(proto_cobs_decode(enc.data(), enc.size(), out, 4), -1);  // needs 5
}

TEST(ProtocolFrame, EncodesThenDeframesEveryRequestKind) {
  std::vector<proto_request_t> requests(14);
  for (size_t i = 0; i < requests.size(); ++i) {
    std::memset(&requests[i], 0, sizeof requests[i]);
    requests[i].seq = static_cast<uint8_t>(i + 1);
    requests[i].command = static_cast<uint8_t>(PROTO_CMD_HELLO + i);
  }
  requests[1].arg.set_led.channel = 63;
  requests[3].arg.arm.channel = 7;
  requests[4].arg.pulse = {PROTO_OUTPUT_SHUTTER, 1500};
  requests[5].arg.status.flags = PROTO_STATUS_FLAG_CLEAR_FAULTS;
  requests[6].arg.settings_get = {PROTO_SETTING_LED_AZIMUTH_CDEG, 12};
  requests[7].arg.settings_set = {PROTO_SETTING_MAX_ON_MS, 0, -123456};  // sign survives
  requests[10].arg.channel_status.channel = 5;
  requests[12].arg.stage_move.target = -1234567;  // STAGE_MOVE, sign survives

  Bytes stream;
  for (const auto& r : requests) {
    uint8_t packet[PROTO_MAX_PACKET];
    const size_t n = proto_encode_request(&r, packet, sizeof packet);
    ASSERT_GT(n, 0u);
    const Bytes f = Frame(Bytes(packet, packet + n));
    stream.insert(stream.end(), f.begin(), f.end());
  }
  const DeframeLog log = Deframe(stream);
  ASSERT_EQ(log.packets.size(), requests.size());
  for (size_t i = 0; i < requests.size(); ++i) {
    proto_request_t back;
    ASSERT_EQ(proto_parse_request(log.packets[i].data(), log.packets[i].size(), &back), PROTO_OK);
    EXPECT_EQ(back.seq, requests[i].seq);
    EXPECT_EQ(back.command, requests[i].command);
  }
  proto_request_t r;
  proto_parse_request(log.packets[4].data(), log.packets[4].size(), &r);
  EXPECT_EQ(r.arg.pulse.output, PROTO_OUTPUT_SHUTTER);
  EXPECT_EQ(r.arg.pulse.duration_ms, 1500);
  proto_parse_request(log.packets[7].data(), log.packets[7].size(), &r);
  EXPECT_EQ(r.arg.settings_set.key, PROTO_SETTING_MAX_ON_MS);
  EXPECT_EQ(r.arg.settings_set.value, -123456);
  proto_parse_request(log.packets[6].data(), log.packets[6].size(), &r);
  EXPECT_EQ(r.arg.settings_get.index, 12);
  proto_parse_request(log.packets[12].data(), log.packets[12].size(), &r);
  EXPECT_EQ(r.command, PROTO_CMD_STAGE_MOVE);
  EXPECT_EQ(r.arg.stage_move.target, -1234567);
  EXPECT_EQ(log.packets[12].size(), 6u);  // seq, command, i32
}

TEST(ProtocolFrame, LargestPacketFitsAndOversizeIsRejected) {
  Bytes max(PROTO_MAX_PACKET_NO_CRC, 0xAB);
  const Bytes f = Frame(max);
  ASSERT_FALSE(f.empty());
  EXPECT_LE(f.size(), PROTO_MAX_FRAME);
  const DeframeLog ok = Deframe(f);
  ASSERT_EQ(ok.packets.size(), 1u);
  EXPECT_EQ(ok.packets[0], max);

  Bytes too_big(PROTO_MAX_PACKET_NO_CRC + 1, 0xAB);
  uint8_t frame[PROTO_MAX_FRAME];
  EXPECT_EQ(proto_frame_encode(too_big.data(), too_big.size(), frame, sizeof frame), 0u);

  // 500 non-zero bytes then a delimiter: exactly one OVERSIZE, and the next frame is fine.
  Bytes stream(500, 0x42);
  stream.push_back(0);
  const Bytes good = Frame({9, PROTO_CMD_HELLO});
  stream.insert(stream.end(), good.begin(), good.end());
  const DeframeLog log = Deframe(stream);
  ASSERT_EQ(log.results.size(), 2u);
  EXPECT_EQ(log.results[0], PROTO_DEFRAME_ERROR);
  EXPECT_EQ(log.errors[0], PROTO_ERR_OVERSIZE);
  EXPECT_EQ(log.results[1], PROTO_DEFRAME_PACKET);
  EXPECT_EQ(log.packets[0], (Bytes{9, PROTO_CMD_HELLO}));
}

TEST(ProtocolFrame, EveryBitFlipIsCaughtAsBadCrcOrBadFrame) {
  // CRC-16 detects all single-bit errors; a flip that creates a 0x00 splits the frame instead.
  const Bytes packet = {42, PROTO_CMD_SETTINGS_SET, PROTO_SETTING_MAX_ON_MS, 0, 0x88, 0x13, 0, 0};
  const Bytes good = Frame(packet);
  int crc_errors = 0;
  for (size_t i = 0; i + 1 < good.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      Bytes bad = good;
      bad[i] ^= static_cast<uint8_t>(1u << bit);
      const DeframeLog log = Deframe(bad);
      EXPECT_TRUE(log.packets.empty()) << "byte " << i << " bit " << bit;
      ASSERT_FALSE(log.results.empty()) << "byte " << i << " bit " << bit << ": nothing reported";
      for (uint8_t e : log.errors) {
        EXPECT_TRUE(e == PROTO_ERR_CRC || e == PROTO_ERR_FRAME) << "error " << int(e);
        crc_errors += e == PROTO_ERR_CRC;
      }
    }
  }
  EXPECT_GT(crc_errors, 0);
}

TEST(ProtocolFrame, BadCrcReportsTheSequenceNumberBestEffort) {
  Bytes f = Frame({77, PROTO_CMD_STATUS, 0});
  f[f.size() - 2] ^= 0x01;  // last CRC byte; COBS stays valid
  const DeframeLog log = Deframe(f);
  ASSERT_EQ(log.errors.size(), 1u);
  EXPECT_EQ(log.errors[0], PROTO_ERR_CRC);
  EXPECT_EQ(log.error_seqs[0], 77);
}

TEST(ProtocolFrame, TruncatedFramesAreRejectedAndTheStreamRecovers) {
  const Bytes good = Frame({5, PROTO_CMD_SET_LED, 3});
  for (size_t cut = 1; cut + 1 < good.size(); ++cut) {
    Bytes stream(good.begin(), good.begin() + static_cast<std::ptrdiff_t>(cut));
    stream.push_back(0);  // line cut: the next delimiter ends the fragment
    stream.insert(stream.end(), good.begin(), good.end());
    const DeframeLog log = Deframe(stream);
    ASSERT_EQ(log.packets.size(), 1u) << "cut " << cut;
    EXPECT_EQ(log.packets[0], (Bytes{5, PROTO_CMD_SET_LED, 3}));
    ASSERT_EQ(log.errors.size(), 1u) << "cut " << cut;
    EXPECT_TRUE(log.errors[0] == PROTO_ERR_FRAME || log.errors[0] == PROTO_ERR_CRC);
  }
}

TEST(ProtocolFrame, RandomGarbageNeverYieldsAPacketThatIsNotThere) {
  std::mt19937 rng(2024);
  int packets = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    Bytes g = RandomBytes(rng, 1 + rng() % 80);
    g.push_back(0);
    packets += static_cast<int>(Deframe(g).packets.size());
  }
  // A random frame passes CRC-16 with probability ~1/65536 per frame; 2000 trials: expect 0.
  EXPECT_LE(packets, 1);
  // And after garbage the deframer still finds a real frame.
  Bytes stream = RandomBytes(rng, 300);
  const Bytes good = Frame({1, PROTO_CMD_HELLO});
  stream.push_back(0);
  stream.insert(stream.end(), good.begin(), good.end());
  const DeframeLog log = Deframe(stream);
  ASSERT_FALSE(log.packets.empty());
  EXPECT_EQ(log.packets.back(), (Bytes{1, PROTO_CMD_HELLO}));
}

TEST(ProtocolFrame, RealTimeByteIsRecognisedOnlyAtAFrameBoundary) {
  Bytes stream = {PROTO_RT_ALL_OFF, 0x00, PROTO_RT_ALL_OFF, PROTO_RT_ALL_OFF};
  DeframeLog log = Deframe(stream);
  ASSERT_EQ(log.results.size(), 3u);
  for (auto r : log.results) EXPECT_EQ(r, PROTO_DEFRAME_RT_ALL_OFF);

  // Inside a frame 0xFF is data: a packet carrying 0xFF bytes decodes intact.
  const Bytes packet = {0xFF, PROTO_CMD_SETTINGS_SET, 8, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF};
  log = Deframe(Frame(packet));
  ASSERT_EQ(log.packets.size(), 1u);
  EXPECT_EQ(log.packets[0], packet);
  EXPECT_EQ(std::count(log.results.begin(), log.results.end(), PROTO_DEFRAME_RT_ALL_OFF), 0);
  // A COBS frame of our size never starts with 0xFF.
  EXPECT_NE(Frame(packet)[0], PROTO_RT_ALL_OFF);
}

TEST(ProtocolFrame, EmptyFramesAreIgnored) {
  const DeframeLog log = Deframe({0, 0, 0});
  EXPECT_TRUE(log.results.empty());
}

TEST(ProtocolParser, RejectsUnknownCommandsAndWrongLengths) {
  proto_request_t r;
  const Bytes unknown = {1, 0x3E};
  EXPECT_EQ(proto_parse_request(unknown.data(), unknown.size(), &r), PROTO_ERR_UNKNOWN_COMMAND);
  const Bytes reply_type = {1, PROTO_TYPE_ACK, PROTO_CMD_HELLO};
  EXPECT_EQ(proto_parse_request(reply_type.data(), reply_type.size(), &r), PROTO_ERR_UNKNOWN_COMMAND);
  const Bytes short_led = {1, PROTO_CMD_SET_LED};
  EXPECT_EQ(proto_parse_request(short_led.data(), short_led.size(), &r), PROTO_ERR_LENGTH);
  const Bytes long_hello = {1, PROTO_CMD_HELLO, 0};
  EXPECT_EQ(proto_parse_request(long_hello.data(), long_hello.size(), &r), PROTO_ERR_LENGTH);
  const Bytes one = {1};
  EXPECT_EQ(proto_parse_request(one.data(), one.size(), &r), PROTO_ERR_FRAME);
  for (int cmd = 0; cmd < 256; ++cmd) {
    const int size = proto_request_payload_size(static_cast<uint8_t>(cmd));
    if (size < 0) continue;
    Bytes p(2 + static_cast<size_t>(size), 0);
    p[1] = static_cast<uint8_t>(cmd);
    EXPECT_EQ(proto_parse_request(p.data(), p.size(), &r), PROTO_OK) << "command " << cmd;
  }
}

TEST(ProtocolParser, ChecksArgumentsAgainstTheLimits) {
  const proto_limits_t limits = {16, 2000};
  proto_request_t r{};
  r.command = PROTO_CMD_SET_LED;
  r.arg.set_led.channel = 15;
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_OK);
  r.arg.set_led.channel = 16;
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_CHANNEL);
  r.command = PROTO_CMD_ARM;
  r.arg.arm.channel = 200;
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_CHANNEL);
  r.command = PROTO_CMD_PULSE;
  r.arg.pulse = {PROTO_OUTPUT_FLASH, 2000};
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_OK);
  r.arg.pulse = {PROTO_OUTPUT_FLASH, 2001};
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_ARGUMENT);
  r.arg.pulse = {PROTO_OUTPUT_FLASH, 0};
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_ARGUMENT);
  r.arg.pulse = {7, 10};
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_ARGUMENT);
  r.command = PROTO_CMD_STAGE_MOVE;
  r.arg.stage_move.target = -PROTO_STAGE_MAX_TARGET;
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_OK);
  r.arg.stage_move.target = PROTO_STAGE_MAX_TARGET + 1;
  EXPECT_EQ(proto_check_request(&r, &limits), PROTO_ERR_ARGUMENT);
}

TEST(ProtocolSettings, RangesAreEnforcedNeverClamped) {
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, 1000), PROTO_OK);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_COMMS_TIMEOUT_MS, 0, 49), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_COMMS_TIMEOUT_MS, 1, 1000), PROTO_ERR_SETTING_KEY);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_MAX_ON_MS, 0, 0), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_CHANNEL_COUNT, 0, 65), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_LED_AZIMUTH_CDEG, 63, 35999), PROTO_OK);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_LED_AZIMUTH_CDEG, 64, 0), PROTO_ERR_SETTING_KEY);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_LED_ELEVATION_CDEG, 0, -9001), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(0, 0, 0), PROTO_ERR_SETTING_KEY);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_KEY_LAST + 1, 0, 0), PROTO_ERR_SETTING_KEY);
  EXPECT_EQ(proto_default_azimuth_cdeg(16, 64), 9000);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_STEPS_PER_REV, 0, PROTO_DEFAULT_STAGE_STEPS_PER_REV), PROTO_OK);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_STEPS_PER_REV, 0, 7), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_MAX_SPEED_SPS, 0, PROTO_STAGE_MAX_SPS), PROTO_OK);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_MAX_SPEED_SPS, 0, PROTO_STAGE_MAX_SPS + 1),
            PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_ACCEL_SPS2, 0, 99), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_HOME_TIMEOUT_MS, 0, 99), PROTO_ERR_SETTING_VALUE);
  EXPECT_EQ(proto_setting_check(PROTO_SETTING_STAGE_HOME_SPEED_SPS, 1, 400), PROTO_ERR_SETTING_KEY);
}

TEST(ProtocolReplies, BuildAndParseRoundTrip) {
  proto_status_t s{};
  s.state = PROTO_STATE_LIT;
  s.channel = 12;
  s.armed_channel = PROTO_NO_CHANNEL;
  s.outputs = PROTO_OUTPUT_BIT_FLASH;
  s.on_time_ms = 4999;
  s.last_on_time_ms = 0xDEADBEEF;
  s.total_on_time_ms = 123456789;
  s.faults = PROTO_FAULT_COMMS_TIMEOUT | PROTO_FAULT_BROWNOUT_RESET;
  s.heat_permille = 999;
  s.hottest_channel = 3;
  s.hottest_permille = 1000;
  s.uptime_ms = 0x01020304;
  s.rx_overflows = 7;
  s.frame_errors = 65535;
  s.rt_all_off_count = 2;
  uint8_t payload[PROTO_STATUS_SIZE];
  ASSERT_EQ(proto_encode_status(&s, payload), PROTO_STATUS_SIZE);
  uint8_t packet[PROTO_MAX_PACKET];
  const size_t n = proto_build_ack(packet, 200, PROTO_CMD_STATUS, payload, sizeof payload);
  ASSERT_EQ(n, 3 + PROTO_STATUS_SIZE);
  proto_reply_t r;
  ASSERT_EQ(proto_parse_reply(packet, n, &r), PROTO_OK);
  EXPECT_EQ(r.seq, 200);
  EXPECT_EQ(r.type, PROTO_TYPE_ACK);
  EXPECT_EQ(r.code, PROTO_CMD_STATUS);
  proto_status_t back;
  std::memset(&back, 0, sizeof back);
  ASSERT_EQ(proto_decode_status(r.payload, r.payload_len, &back), PROTO_OK);
  EXPECT_EQ(std::memcmp(&back, &s, sizeof s), 0);  // every field; padding zero in both
  EXPECT_EQ(proto_decode_status(r.payload, r.payload_len - 1, &back), PROTO_ERR_LENGTH);

  const size_t e = proto_build_error(packet, 9, PROTO_CMD_SET_LED, PROTO_ERR_TOO_HOT);
  ASSERT_EQ(proto_parse_reply(packet, e, &r), PROTO_OK);
  EXPECT_EQ(r.type, PROTO_TYPE_ERROR);
  EXPECT_EQ(r.code, PROTO_CMD_SET_LED);
  EXPECT_EQ(r.error, PROTO_ERR_TOO_HOT);
  EXPECT_STREQ(proto_error_name(r.error), "TOO_HOT");

  proto_hello_t h{PROTO_VERSION, 1, 2, 3, 64, 64, 0x3F, 0x11223344, 8, 1};
  uint8_t hp[PROTO_HELLO_SIZE];
  proto_encode_hello(&h, hp);
  const size_t ev = proto_build_event(packet, 5, PROTO_EVENT_BOOT, hp, sizeof hp);
  ASSERT_EQ(proto_parse_reply(packet, ev, &r), PROTO_OK);
  EXPECT_EQ(r.type, PROTO_TYPE_EVENT);
  proto_hello_t hb;
  ASSERT_EQ(proto_decode_hello(r.payload, r.payload_len, &hb), PROTO_OK);
  EXPECT_EQ(hb.boot_count, 0x11223344u);
  EXPECT_EQ(hb.fw_patch, 3);

  proto_stage_status_t st{PROTO_STAGE_MOVING, 1, 1, 0, PROTO_STAGE_RESULT_DONE, -400, 2000000000, 1600};
  uint8_t sp[PROTO_STAGE_STATUS_SIZE];
  ASSERT_EQ(proto_encode_stage_status(&st, sp), PROTO_STAGE_STATUS_SIZE);
  proto_stage_status_t stb;
  std::memset(&stb, 0, sizeof stb);
  ASSERT_EQ(proto_decode_stage_status(sp, sizeof sp, &stb), PROTO_OK);
  EXPECT_EQ(stb.state, st.state);
  EXPECT_EQ(stb.homed, 1);
  EXPECT_EQ(stb.enabled, 1);
  EXPECT_EQ(stb.home_switch, 0);
  EXPECT_EQ(stb.last_result, st.last_result);
  EXPECT_EQ(stb.position, -400);
  EXPECT_EQ(stb.target, 2000000000);
  EXPECT_EQ(stb.speed_sps, 1600);
  EXPECT_EQ(proto_decode_stage_status(sp, sizeof sp - 1, &stb), PROTO_ERR_LENGTH);
  proto_stage_event_t se{PROTO_STAGE_RESULT_COMMS_TIMEOUT, -77}, seb{};
  uint8_t ep[PROTO_STAGE_EVENT_SIZE];
  ASSERT_EQ(proto_encode_stage_event(&se, ep), PROTO_STAGE_EVENT_SIZE);
  ASSERT_EQ(proto_decode_stage_event(ep, sizeof ep, &seb), PROTO_OK);
  EXPECT_EQ(seb.result, se.result);
  EXPECT_EQ(seb.position, -77);
  EXPECT_STREQ(proto_error_name(PROTO_ERR_NOT_HOMED), "NOT_HOMED");
  EXPECT_STREQ(proto_command_name(PROTO_CMD_STAGE_MOVE), "STAGE_MOVE");

  const Bytes not_a_reply = {1, PROTO_CMD_HELLO, 0};
  EXPECT_EQ(proto_parse_reply(not_a_reply.data(), not_a_reply.size(), &r), PROTO_ERR_FRAME);
  const Bytes short_error = {1, PROTO_TYPE_ERROR, 2};
  EXPECT_EQ(proto_parse_reply(short_error.data(), short_error.size(), &r), PROTO_ERR_FRAME);
}

TEST(ProtocolSequence, SequenceNumbersSurviveTheRoundTripAndZeroIsUnsequenced) {
  for (int seq = 0; seq < 256; ++seq) {
    proto_request_t r{};
    r.seq = static_cast<uint8_t>(seq);
    r.command = PROTO_CMD_ALL_OFF;
    uint8_t packet[PROTO_MAX_PACKET];
    const size_t n = proto_encode_request(&r, packet, sizeof packet);
    const DeframeLog log = Deframe(Frame(Bytes(packet, packet + n)));
    ASSERT_EQ(log.packets.size(), 1u);
    proto_request_t back;
    ASSERT_EQ(proto_parse_request(log.packets[0].data(), log.packets[0].size(), &back), PROTO_OK);
    EXPECT_EQ(back.seq, seq);
  }
  EXPECT_EQ(PROTO_SEQ_UNSEQUENCED, 0);
}

}  // namespace
