#include "tracking/image_input.hpp"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

namespace ptz::tracking {

const char* to_string(PixelFormat format) {
  switch (format) {
    case PixelFormat::kMono8: return "Mono8";
    case PixelFormat::kBayerRG8: return "BayerRG8";
    case PixelFormat::kBayerGR8: return "BayerGR8";
    case PixelFormat::kBayerGB8: return "BayerGB8";
    case PixelFormat::kBayerBG8: return "BayerBG8";
  }
  return "unknown";
}

PixelFormat pixel_format_from_string(const std::string& name) {
  for (const PixelFormat f : {PixelFormat::kMono8, PixelFormat::kBayerRG8, PixelFormat::kBayerGR8,
                              PixelFormat::kBayerGB8, PixelFormat::kBayerBG8}) {
    if (name == to_string(f)) return f;
  }
  throw std::invalid_argument("pixel format '" + name +
                              "' is not one of Mono8, BayerRG8, "
                              "BayerGR8, BayerGB8, BayerBG8");
}

cv::Size working_size(cv::Size full, double effective_scale) {
  return {std::max(1, static_cast<int>(std::lround(full.width * effective_scale))),
          std::max(1, static_cast<int>(std::lround(full.height * effective_scale)))};
}

namespace {

constexpr double kBayerGreenScale = 0.5;

// Averages the two greens of each 2x2 quad. `green_on_even_diagonal` is true when the greens sit at
// (0,0) and (1,1) of the quad (GR / GB layouts), false when at (0,1) and (1,0) (RG / BG layouts).
void bayer_green_quads(const cv::Mat& raw, bool green_on_even_diagonal, cv::Mat* out) {
  const int w = raw.cols / 2, h = raw.rows / 2;
  out->create(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    const uint8_t* r0 = raw.ptr<uint8_t>(2 * y);
    const uint8_t* r1 = raw.ptr<uint8_t>(2 * y + 1);
    uint8_t* o = out->ptr<uint8_t>(y);
    if (green_on_even_diagonal) {
      for (int x = 0; x < w; ++x) o[x] = static_cast<uint8_t>((r0[2 * x] + r1[2 * x + 1] + 1) >> 1);
    } else {
      for (int x = 0; x < w; ++x) o[x] = static_cast<uint8_t>((r0[2 * x + 1] + r1[2 * x] + 1) >> 1);
    }
  }
}

}  // namespace

double to_working_gray(const cv::Mat& raw, PixelFormat format, double scale, cv::Mat* out) {
  if (raw.empty() || raw.type() != CV_8UC1) {
    throw std::invalid_argument("to_working_gray: frame must be a non-empty CV_8UC1 image");
  }
  if (!(scale > 0.0 && scale <= 1.0)) {
    throw std::invalid_argument("to_working_gray: scale " + std::to_string(scale) +
                                " outside (0, 1]");
  }
  if (format == PixelFormat::kMono8) {
    if (scale == 1.0) {
      raw.copyTo(*out);
    } else {
      cv::resize(raw, *out, working_size(raw.size(), scale), 0, 0, cv::INTER_AREA);
    }
    return scale;
  }
  const bool even_diagonal = format == PixelFormat::kBayerGR8 || format == PixelFormat::kBayerGB8;
  if (scale >= kBayerGreenScale) {
    bayer_green_quads(raw, even_diagonal, out);
    return kBayerGreenScale;
  }
  cv::Mat green;
  bayer_green_quads(raw, even_diagonal, &green);
  cv::resize(green, *out, working_size(raw.size(), scale), 0, 0, cv::INTER_AREA);
  return scale;
}

}  // namespace ptz::tracking
