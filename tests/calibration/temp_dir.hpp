// A fresh, empty folder for one test case: <system temp>/<prefix><name>_<pid>.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>

namespace ptz::calibration {

inline std::string fresh_temp_dir(const std::string& prefix, const std::string& name) {
  const std::filesystem::path p = std::filesystem::temp_directory_path() /
                                  (prefix + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace ptz::calibration
