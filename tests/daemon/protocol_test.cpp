#include "daemon/protocol.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdio>
#include <fstream>
#include <random>

namespace ptz::daemon {
namespace {

const std::string kToken = "0123456789abcdef0123";

TEST(Protocol, VersionGreetingIsVersioned) {
  EXPECT_EQ(to_line(version_message("0.1.0")),
            "{\"class\":\"VERSION\",\"proto_major\":1,\"proto_minor\":2,\"release\":\"0.1.0\"}\n");
}

TEST(Protocol, WatchAndPollNeedNoToken) {
  const ParsedRequest watch = parse_request(R"({"class":"WATCH","enable":false})", kToken);
  ASSERT_TRUE(watch.request.has_value()) << watch.error;
  EXPECT_FALSE(std::get<WatchRequest>(*watch.request).enable);
  EXPECT_FALSE(watch.needs_token);
  EXPECT_TRUE(parse_request(R"({"class":"POLL"})", kToken).request.has_value());
}

TEST(Protocol, CommandsNeedTheToken) {
  EXPECT_EQ(parse_request(R"({"class":"PARK"})", kToken).error, "PARK needs a \"token\"");
  EXPECT_EQ(parse_request(R"({"class":"PARK","token":"wrong"})", kToken).error, "bad token");
  // An empty daemon token (none configured) refuses every command.
  EXPECT_EQ(parse_request(R"({"class":"PARK","token":""})", "").error, "bad token");
  const ParsedRequest park = parse_request(R"({"class":"PARK","token":")" + kToken + "\"}", kToken);
  EXPECT_TRUE(park.request.has_value());
  EXPECT_TRUE(park.needs_token);
}

TEST(Protocol, SlewIsCheckedAndConvertedToRadians) {
  const std::string prefix = R"({"class":"SLEW","token":")" + kToken + "\",";
  const ParsedRequest ok = parse_request(prefix + R"("pan_deg":90,"tilt_deg":-45})", kToken);
  ASSERT_TRUE(ok.request.has_value()) << ok.error;
  EXPECT_NEAR(std::get<SlewRequest>(*ok.request).pan_rad, 1.5707963267948966, 1e-15);
  EXPECT_EQ(parse_request(prefix + R"("pan_deg":90,"tilt_deg":120})", kToken).error,
            "'tilt_deg' must be in [-90, 90]");
  EXPECT_EQ(parse_request(prefix + R"("pan_deg":"east","tilt_deg":0})", kToken).error,
            "'pan_deg' must be a number");
  EXPECT_EQ(parse_request(prefix + R"("tilt_deg":0})", kToken).error, "'pan_deg' is required");
}

TEST(Protocol, RecordStartsInANamedFolderAndStops) {
  const std::string prefix = R"({"class":"RECORD","token":")" + kToken + "\",";
  const ParsedRequest start = parse_request(prefix + R"("enable":true,"name":"run-2026.12_a"})", kToken);
  ASSERT_TRUE(start.request.has_value()) << start.error;
  EXPECT_TRUE(std::get<RecordRequest>(*start.request).enable);
  EXPECT_EQ(std::get<RecordRequest>(*start.request).name, "run-2026.12_a");
  const ParsedRequest stop = parse_request(prefix + R"("enable":false})", kToken);
  ASSERT_TRUE(stop.request.has_value()) << stop.error;
  EXPECT_FALSE(std::get<RecordRequest>(*stop.request).enable);
  EXPECT_EQ(parse_request(R"({"class":"RECORD","enable":false})", kToken).error,
            "RECORD needs a \"token\"");
  // No path may leave the recordings folder.
  for (const char* bad : {R"("../etc")", R"("a/b")", R"(".hidden")", R"("")", R"("x y")"}) {
    const ParsedRequest r = parse_request(prefix + R"("enable":true,"name":)" + bad + "}", kToken);
    EXPECT_FALSE(r.request.has_value()) << bad;
    EXPECT_NE(r.error.find("'name' must be"), std::string::npos) << bad << ": " << r.error;
  }
  EXPECT_FALSE(valid_recording_name(std::string(65, 'a')));
  EXPECT_TRUE(valid_recording_name(std::string(64, 'a')));
  EXPECT_NE(parse_request(prefix + R"("enable":true})", kToken).error.find("needs a \"name\""),
            std::string::npos);
  EXPECT_EQ(parse_request(prefix + R"("enable":false,"name":"x"})", kToken).error,
            "'name' is for starting a recording only");
}

TEST(Protocol, MalformedRequestsGetReasons) {
  EXPECT_EQ(parse_request("{not json", kToken).error, "malformed JSON");
  EXPECT_EQ(parse_request("[1,2]", kToken).error, "a request must be a JSON object");
  EXPECT_EQ(parse_request(R"({"enable":true})", kToken).error, "missing \"class\"");
  EXPECT_EQ(parse_request(R"({"class":"LAUNCH"})", kToken).error, "unknown class 'LAUNCH'");
  EXPECT_EQ(parse_request(R"({"class":"WATCH","verbose":1})", kToken).error,
            "unknown field 'verbose'");
  EXPECT_EQ(parse_request(R"({"class":"SELECT","token":")" + kToken + R"(","id":1.5})", kToken).error,
            "'id' must be an integer");
}

TEST(LineSplitter, SplitsLinesAcrossChunksAndRefusesLongOnes) {
  LineSplitter splitter;
  std::vector<LineSplitter::Line> lines;
  std::string chunk = "{\"class\":\"PO";
  splitter.feed(chunk, &lines);
  EXPECT_TRUE(lines.empty());
  chunk = "LL\"}\r\n{\"class\":\"WATCH\"}\n";
  splitter.feed(chunk, &lines);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_EQ(lines[0].text, "{\"class\":\"POLL\"}");
  EXPECT_EQ(lines[1].text, "{\"class\":\"WATCH\"}");
  // A 10 KiB line arriving in pieces: one too_long entry, nothing buffered, then normal again.
  lines.clear();
  for (int i = 0; i < 10; ++i) {
    std::string piece(1024, 'x');
    splitter.feed(piece, &lines);
  }
  std::string tail = "yyy\n{\"class\":\"POLL\"}\n";
  splitter.feed(tail, &lines);
  ASSERT_EQ(lines.size(), 2u);
  EXPECT_TRUE(lines[0].too_long);
  EXPECT_EQ(lines[1].text, "{\"class\":\"POLL\"}");
}

TEST(LineSplitter, ExactlyAtTheLimit) {
  LineSplitter splitter;
  std::vector<LineSplitter::Line> lines;
  std::string line(kMaxRequestBytes - 1, 'a');  // + newline = the limit
  line += '\n';
  splitter.feed(line, &lines);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_FALSE(lines[0].too_long);
  std::string over(kMaxRequestBytes, 'a');
  over += '\n';
  lines.clear();
  splitter.feed(over, &lines);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_TRUE(lines[0].too_long);
}

// Random bytes and mutated valid requests: every line yields a request or a reason, never a crash.
TEST(Protocol, RandomInputNeverCrashes) {
  std::mt19937 rng(42);
  const std::vector<std::string> seeds = {
      R"({"class":"SLEW","token":")" + kToken + R"(","pan_deg":10,"tilt_deg":5})",
      R"({"class":"WATCH","enable":true})", R"({"class":"SELECT","id":3,"token":"x"})"};
  LineSplitter splitter;
  for (int i = 0; i < 20000; ++i) {
    std::string s = seeds[i % seeds.size()];
    const int edits = 1 + static_cast<int>(rng() % 6);
    for (int e = 0; e < edits; ++e) {
      const size_t pos = rng() % (s.size() + 1);
      switch (rng() % 3) {
        case 0: s.insert(pos, 1, static_cast<char>(rng() % 256)); break;
        case 1: if (pos < s.size()) s.erase(pos, 1); break;
        default: if (pos < s.size()) s[pos] = static_cast<char>(rng() % 256); break;
      }
    }
    s += '\n';
    std::vector<LineSplitter::Line> lines;
    splitter.feed(s, &lines);
    for (const auto& line : lines) {
      const ParsedRequest r = parse_request(line.text, kToken);
      ASSERT_TRUE(r.request.has_value() != !r.error.empty()) << line.text;
      // Error replies must serialise even when they echo invalid UTF-8.
      EXPECT_FALSE(to_line(error_message(r.error)).empty());
    }
  }
}

TEST(TokenFile, RefusesFilesOthersCanRead) {
  const std::string path = "/tmp/ptztrack-token-test-" + std::to_string(::getpid());
  std::ofstream(path) << kToken << "\n";
  ::chmod(path.c_str(), 0644);
  EXPECT_THROW(read_token_file(path), std::runtime_error);
  ::chmod(path.c_str(), 0600);
  EXPECT_EQ(read_token_file(path), kToken);
  std::ofstream(path) << "short\n";
  EXPECT_THROW(read_token_file(path), std::runtime_error);
  std::remove(path.c_str());
  EXPECT_THROW(read_token_file(path), std::runtime_error);
}

TEST(TokenCompare, EqualOnlyWhenIdentical) {
  EXPECT_TRUE(tokens_equal("abc", "abc"));
  EXPECT_FALSE(tokens_equal("abc", "abd"));
  EXPECT_FALSE(tokens_equal("abc", "abcd"));
}

}  // namespace
}  // namespace ptz::daemon
