#include "sim/recording/reader.hpp"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

namespace ptz::sim::recording {
namespace {
namespace fs = std::filesystem;
}  // namespace

const FramePayload* Record::frame() const {
  if (type() != RecordType::kFrame || payload.size() < sizeof(FramePayload)) return nullptr;
  const auto* f = reinterpret_cast<const FramePayload*>(payload.data());
  const std::uint64_t pixels = static_cast<std::uint64_t>(f->width) * f->height;
  return payload.size() == sizeof(FramePayload) + pixels ? f : nullptr;
}

const std::uint8_t* Record::pixels() const {
  return frame() != nullptr ? payload.data() + sizeof(FramePayload) : nullptr;
}

const AxisSamplePayload* Record::axis() const {
  if (type() != RecordType::kAxisSample || payload.size() != sizeof(AxisSamplePayload)) {
    return nullptr;
  }
  return reinterpret_cast<const AxisSamplePayload*>(payload.data());
}

std::string Record::text() const {
  if (type() != RecordType::kText) return "";
  return std::string(reinterpret_cast<const char*>(payload.data()), payload.size());
}

RecordingReader::RecordingReader(const std::string& dir) : dir_(dir) {
  const fs::path manifest_path = fs::path(dir) / "manifest.json";
  std::ifstream in(manifest_path);
  if (!in) throw std::runtime_error(manifest_path.string() + ": missing (not a recording?)");
  manifest_ = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (manifest_.is_discarded() || !manifest_.is_object()) {
    throw std::runtime_error(manifest_path.string() + ": not valid JSON");
  }
  const auto format = manifest_.find("format");
  if (format == manifest_.end() || *format != "ptztrack-recording") {
    throw std::runtime_error(manifest_path.string() + ": \"format\" is not ptztrack-recording");
  }
  const auto version = manifest_.find("version");
  if (version == manifest_.end() || !version->is_number_integer() ||
      version->get<int>() != kFormatVersion) {
    throw std::runtime_error(manifest_path.string() + ": unsupported format version (this reader "
                             "reads version " + std::to_string(kFormatVersion) + ")");
  }
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("seg-", 0) == 0 && entry.path().extension() == ".ptzrec") {
      segments_.push_back(entry.path().string());
    }
  }
  std::sort(segments_.begin(), segments_.end());  // zero-padded indices sort in time order
}

RecordingReader::~RecordingReader() {
  if (file_ != nullptr) std::fclose(file_);
}

bool RecordingReader::fail(const std::string& why) {
  stop_reason_ = fs::path(segments_[segment_]).filename().string() + " offset " +
                 std::to_string(offset_) + ": " + why;
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
  segment_ = segments_.size();
  return false;
}

bool RecordingReader::open_next_segment() {
  while (segment_ < segments_.size()) {
    if (file_ == nullptr) {
      file_ = std::fopen(segments_[segment_].c_str(), "rb");
      offset_ = 0;
      if (file_ == nullptr) return fail(std::string("cannot open: ") + std::strerror(errno));
      return true;
    }
    std::fclose(file_);
    file_ = nullptr;
    ++segment_;
  }
  return false;
}

bool RecordingReader::next(Record* record) {
  if (!stop_reason_.empty()) return false;
  if (file_ == nullptr && !open_next_segment()) return false;
  for (;;) {
    RecordHeader header;
    const size_t got = std::fread(&header, 1, sizeof header, file_);
    if (got == 0 && std::feof(file_)) {
      if (!open_next_segment()) return false;  // clean end of this segment: the next one
      continue;
    }
    if (got != sizeof header) return fail("truncated record header");
    if (header.magic != kRecordMagic) return fail("bad record magic");
    if (crc32(&header, offsetof(RecordHeader, header_crc32)) != header.header_crc32) {
      return fail("record header CRC mismatch");
    }
    if (header.payload_bytes > kMaxPayloadBytes) return fail("record larger than 64 MiB");
    record->header = header;
    record->payload.resize(header.payload_bytes);
    if (std::fread(record->payload.data(), 1, header.payload_bytes, file_) != header.payload_bytes) {
      return fail("truncated record payload");
    }
    if (crc32(record->payload.data(), record->payload.size()) != header.payload_crc32) {
      return fail("record payload CRC mismatch");
    }
    offset_ += sizeof header + header.payload_bytes;
    return true;
  }
}

}  // namespace ptz::sim::recording
