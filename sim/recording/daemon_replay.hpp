// The simulated devices that replay a `ptztrackd --record` recording (docs/recording.md, "Replaying
// a rig recording"). Such a recording has no scenario: its manifest holds the daemon's
// configuration (`config_toml`) and the recorded cameras. From them come the fake cameras (size,
// pixel format, rate, exposure as recorded) and the drives (protocol, node / unit id, port, encoder
// resolution, limits as configured), so that the same configuration, pointed at loopback, drives
// an unmodified ptztrackd against the replay. A recording of the zoom loop (axes[4] "slave_zoom")
// also gets the slave's lens motor, from `[slave.zoom]` (Modbus), replaying its recorded counts.
#pragma once

#include <nlohmann/json.hpp>

#include <optional>
#include <string>
#include <vector>

#include "sim/canopen/canopen_rig.hpp"
#include "sim/scenario.hpp"

namespace ptz::sim::recording {

// Loopback addresses a camera named by Aravis id or serial (not by IPv4 address) is served on.
inline constexpr const char* kReplayMasterAddress = "127.0.0.2";
inline constexpr const char* kReplaySlaveAddress = "127.0.0.3";

struct DaemonReplayRig {
  Scenario scenario;  // cameras and drives only: no world, no targets
  // The CAN frame hub, from the first CANopen axis's "udp:HOST:PORT" interface; empty when the
  // axes name a SocketCAN interface (the default hub is used then; see `notes`).
  std::optional<canopen::CanopenRigOptions> can_hub;
  // What a user must know to point the daemon at the replay, e.g. "master camera: recorded from
  // device 'Basler-123', served at 127.0.0.2 (serial Basler-123)".
  std::vector<std::string> notes;
  // Per drive (parallel to scenario.drives): drive model units per recorded unit. 1 for pan/tilt
  // (rad); the zoom axis is recorded in encoder counts (2 pi / the profile's counts_per_rev).
  std::vector<double> axis_scale;
};

// Throws std::runtime_error naming `where` (the manifest's path) and the key when the manifest or
// its configuration lacks what replay needs or holds a value that cannot be served.
DaemonReplayRig daemon_replay_rig(const nlohmann::json& manifest, const std::string& where);

}  // namespace ptz::sim::recording
