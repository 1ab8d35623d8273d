// Damaged Modbus register maps (tests/support/file_mutations.hpp): each shipped profile, damaged
// 300 ways, parses or is refused with a message naming the file; none crashes (these tests also
// run under AddressSanitizer and UndefinedBehaviorSanitizer in CI).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "drivers/modbus/register_map.hpp"
#include "tests/support/file_mutations.hpp"

namespace ptz::drivers::modbus {
namespace {

TEST(DamagedFiles, RegisterMaps) {
  const std::filesystem::path dir = test::fresh_mutation_dir("regmap");
  std::uint64_t seed = 61;
  for (const char* name : {"leadshine_pr", "plain_position"}) {
    const std::string valid = profile_path(name);
    ASSERT_NO_THROW(load_register_map(valid)) << valid;
    const auto o =
        test::check_every_mutation(test::read_text_file(valid), 300, seed++, dir, name, ".regmap",
                                   [](const std::string& p) { load_register_map(p); });
    EXPECT_GE(o.refused, o.accepted / 2) << name;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace ptz::drivers::modbus
