// Damaged daemon inputs (tests/support/file_mutations.hpp): the shipped configurations, damaged
// 300 ways each, load or are refused with a message naming the file; client request lines and
// metrics request heads, damaged the same ways, are answered or refused and never throw, and
// what is accepted is in range.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <string>
#include <variant>

#include "daemon/config.hpp"
#include "daemon/http_metrics.hpp"
#include "daemon/metrics.hpp"
#include "daemon/protocol.hpp"
#include "tests/support/file_mutations.hpp"

namespace ptz::daemon {
namespace {

namespace fs = std::filesystem;

TEST(DamagedFiles, DaemonConfigurations) {
  const fs::path dir = test::fresh_mutation_dir("config");
  std::uint64_t seed = 71;
  for (const char* name : {"sim", "rig.example"}) {
    const fs::path valid = fs::path(PTZ_SOURCE_DIR) / "config" / (std::string(name) + ".toml");
    // A calibration session's view: the calibration files need not exist yet.
    ASSERT_NO_THROW(load_config(valid.string(), ConfigUse::kCalibrationSession)) << valid;
    const auto o = test::check_every_mutation(
        test::read_text_file(valid), 300, seed++, dir, name, ".toml",
        [](const std::string& p) { load_config(p, ConfigUse::kCalibrationSession); });
    EXPECT_GE(o.refused, o.accepted / 2) << name;
  }
  fs::remove_all(dir);
}

TEST(DamagedInput, RequestLines) {
  const std::string token = "0123456789abcdef";
  const std::string requests[] = {
      R"({"class":"WATCH","enable":true})",
      R"({"class":"POLL"})",
      R"({"class":"SELECT","token":")" + token + R"(","id":3})",
      R"({"class":"SLEW","token":")" + token + R"(","pan_deg":10.5,"tilt_deg":-5})",
      R"({"class":"PARK","token":")" + token + R"("})",
      R"({"class":"TRACKING","token":")" + token + R"(","enable":false})",
      R"({"class":"RECORD","token":")" + token + R"(","enable":true,"name":"run-1"})",
  };
  int accepted = 0, refused = 0;
  std::uint64_t seed = 81;
  for (const std::string& valid : requests) {
    for (const std::string& line : test::mutations_of(valid, 300, seed++)) {
      ParsedRequest r;
      ASSERT_NO_THROW(r = parse_request(line, token)) << line;
      if (!r.request) {
        EXPECT_FALSE(r.error.empty()) << line;
        ++refused;
        continue;
      }
      ++accepted;
      if (const auto* slew = std::get_if<SlewRequest>(&*r.request)) {
        EXPECT_TRUE(std::isfinite(slew->pan_rad) && std::isfinite(slew->tilt_rad)) << line;
        EXPECT_LE(std::abs(slew->tilt_rad), M_PI / 2 + 1e-12) << line;
      }
      if (const auto* rec = std::get_if<RecordRequest>(&*r.request)) {
        if (rec->enable) {
          EXPECT_TRUE(valid_recording_name(rec->name)) << line;
        }
      }
    }
  }
  std::printf("[ mutated  ] request lines: %d accepted, %d refused\n", accepted, refused);
  EXPECT_GT(refused, accepted);
}

// The metrics endpoint's request heads, damaged: always an HTTP status line, never a throw, and
// the exposition only for the one request that asks for it.
TEST(DamagedInput, MetricsRequests) {
  MetricsRegistry registry;
  registry.gauge("ptztrack_test", "a gauge").set(1);
  const std::string valid = "GET /metrics HTTP/1.1\r\nHost: rig:9948\r\nAccept: */*";
  int ok = 0, refused = 0;
  for (const std::string& head : test::mutations_of(valid, 500, 91)) {
    std::string reply;
    ASSERT_NO_THROW(reply = MetricsHttpServer::respond(head, registry)) << head;
    ASSERT_GE(reply.size(), 12u) << head;
    EXPECT_EQ(reply.rfind("HTTP/1.1 ", 0), 0u) << head;
    const bool served = reply.rfind("HTTP/1.1 200", 0) == 0;
    served ? ++ok : ++refused;
    if (served) {
      EXPECT_EQ(head.rfind("GET /metrics", 0), 0u) << head;
    }
  }
  std::printf("[ mutated  ] metrics requests: %d served, %d refused\n", ok, refused);
  EXPECT_GT(refused, 0);
}

}  // namespace
}  // namespace ptz::daemon
