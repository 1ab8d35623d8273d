// Fixture of the configuration tests: a config/ file as shipped, its calibration paths
// ("../build/sim/NAME") moved to placeholder files in a scratch folder, so that load_config() runs
// on it, with one edit at a time.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "daemon/config.hpp"

namespace ptz::daemon {

class ShippedConfigTest : public ::testing::Test {
 protected:
  using Placeholders = std::vector<std::pair<std::string, std::string>>;  // cal/ name, content

  // Makes the scratch folder with `placeholders` in cal/ and reads config/`name` into text_.
  void prepare(const std::string& name, const Placeholders& placeholders) {
    dir_ = std::filesystem::temp_directory_path() /
           ("ptztrack-config-test-" + name + "-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_ / "cal");
    for (const auto& [file, content] : placeholders) std::ofstream(dir_ / "cal" / file) << content;
    text_ = shipped(name);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // config/`name` with every "../build/sim/" path moved to cal/ (the file must have one).
  static std::string shipped(const std::string& name) {
    std::ifstream in(std::filesystem::path(PTZ_SOURCE_DIR) / "config" / name);
    std::stringstream s;
    s << in.rdbuf();
    std::string text = s.str();
    const std::string from = "\"../build/sim/", to = "\"cal/";
    size_t moved = 0;
    for (size_t at = text.find(from); at != std::string::npos; at = text.find(from, at)) {
      text.replace(at, from.size(), to);
      ++moved;
    }
    EXPECT_GT(moved, 0u) << "test fixture: no calibration path in config/" << name;
    return text;
  }
  static void replace(std::string* text, const std::string& from, const std::string& to) {
    const size_t at = text->find(from);
    ASSERT_NE(at, std::string::npos) << "test fixture: '" << from << "' not in the config";
    text->replace(at, from.size(), to);
  }
  std::string write(const std::string& text) const {
    const std::filesystem::path p = dir_ / "ptztrackd.toml";
    std::ofstream(p) << text;
    return p.string();
  }
  // Loads text_ with one edit and returns the error message without the file's path ("" if it
  // loaded).
  std::string error_with(const std::string& from, const std::string& to) {
    std::string text = text_;
    replace(&text, from, to);
    try {
      load_config(write(text));
    } catch (const ConfigError& e) {
      const std::string prefix = (dir_ / "ptztrackd.toml").string() + ": ";
      std::string msg = e.what();
      if (msg.rfind(prefix, 0) == 0) msg.erase(0, prefix.size());
      return msg;
    }
    return "";
  }

  std::filesystem::path dir_;
  std::string text_;
};

}  // namespace ptz::daemon
