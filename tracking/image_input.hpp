// Master frames as they come from the camera (Mono8 or raw Bayer) and their conversion to the
// grey working image the background models run on.
#pragma once

#include <opencv2/core.hpp>
#include <string>

namespace ptz::tracking {

// Pixel layouts accepted by the detector. Bayer names give the colours of the top-left 2x2 quad
// in reading order (GenICam PFNC naming: BayerRG8 = R G / G B).
enum class PixelFormat { kMono8, kBayerRG8, kBayerGR8, kBayerGB8, kBayerBG8 };
const char* to_string(PixelFormat format);
// The inverse of to_string ("Mono8", "BayerRG8", ...); throws std::invalid_argument naming the
// value otherwise.
PixelFormat pixel_format_from_string(const std::string& name);

// Grey working image at `scale` (0 < scale <= 1) of the full-resolution frame `raw` (CV_8UC1).
// Mono8 is resized with area averaging. Bayer uses only the green channel: the two green pixels of
// each 2x2 quad are averaged into one pixel (scale 1/2), then area-resized further if scale < 1/2;
// Bayer input therefore never runs above scale 1/2. Returns the effective scale: working pixel
// (u, v) has its centre at full-resolution pixel ((u + 0.5) / s - 0.5, (v + 0.5) / s - 0.5).
// Throws std::invalid_argument for an empty or non-CV_8UC1 image or a scale outside (0, 1].
double to_working_gray(const cv::Mat& raw, PixelFormat format, double scale, cv::Mat* out);

// Working size for a full-resolution size and effective scale (rounded to nearest).
cv::Size working_size(cv::Size full, double effective_scale);

}  // namespace ptz::tracking
