// Network address pieces shared by the configuration's device and output addresses.
#pragma once

#include <cstdint>
#include <string_view>

namespace ptz::daemon {

// A TCP/UDP port written as decimal digits only, 1..65535 (no sign, space or leading '+').
bool parse_port(std::string_view text, std::uint16_t* port);

}  // namespace ptz::daemon
