// fuzz-links: ptz_core nlohmann_json::nlohmann_json
// fuzz-sources: daemon/protocol.cpp
// Fuzzes the client protocol's input side (daemon/protocol.cpp): random bytes arrive on a
// connection in random pieces, go through the LineSplitter and each line through parse_request,
// and every refusal is sent back as an ERROR line. Invariants: no crash, no exception, no
// sanitizer report; a line handed on is at most kMaxRequestBytes - 1 bytes and holds no newline; a
// refused request says why; a daemon without a token accepts no command that needs one; the
// ERROR line is one line of valid JSON. Input: byte 0 sets the piece length (1..64 bytes).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "daemon/protocol.hpp"

using namespace ptz::daemon;

namespace {
void check(bool ok) {
  if (!ok) std::abort();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const std::size_t piece = 1 + data[0] % 64;
  const std::string token = "0123456789abcdef";
  LineSplitter splitter;
  std::vector<LineSplitter::Line> lines;
  for (std::size_t at = 1; at < size; at += piece) {
    std::string input(reinterpret_cast<const char*>(data) + at, std::min(piece, size - at));
    splitter.feed(input, &lines);
    check(input.empty());
  }
  // The whole input as one line too (as a client that never sends a newline would see it cut).
  lines.push_back({std::string(reinterpret_cast<const char*>(data), size), false});
  for (const LineSplitter::Line& line : lines) {
    if (line.too_long) {
      check(line.text.empty());
      continue;
    }
    const ParsedRequest parsed = parse_request(line.text, token);
    const ParsedRequest without_token = parse_request(line.text, "");
    if (!parsed.request) {
      check(!parsed.error.empty());
      const std::string reply = to_line(error_message(parsed.error));
      check(!reply.empty() && reply.back() == '\n' &&
            reply.find('\n') == reply.size() - 1);
      check(!nlohmann::json::parse(reply, nullptr, false).is_discarded());
    }
    // A daemon without a token accepts no command that needs one.
    if (without_token.needs_token) check(!without_token.request.has_value());
  }
  for (std::size_t i = 0; i + 1 < lines.size(); ++i) {
    check(lines[i].text.size() < kMaxRequestBytes);
    check(lines[i].text.find('\n') == std::string::npos);
  }
  return 0;
}
