#include "sim/recording/daemon_replay.hpp"

#include <arpa/inet.h>

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/modbus/modbus_rig.hpp"

namespace ptz::sim::recording {

namespace {

constexpr double kRadPerDeg = M_PI / 180.0;

[[noreturn]] void fail(const std::string& where, const std::string& key, const std::string& why) {
  throw std::runtime_error(where + ": " + key + ": " + why);
}

bool is_ipv4(const std::string& s) {
  in_addr a{};
  return inet_pton(AF_INET, s.c_str(), &a) == 1;
}

// The Modbus part of a [ROLE.JOINT] section: unit id, register profile and link (a serial line is
// served on a pseudo-terminal, with a note).
void modbus_link_from_config(const toml::table& t, const std::string& section,
                             const std::string& where, DriveSpec* d, DaemonReplayRig* out) {
  const std::string key = "config_toml: [" + section + "]";
  d->protocol = DriveProtocol::kModbus;
  d->unit_id = t["unit_id"].value_or(1);
  if (d->unit_id < 1 || d->unit_id > 247) fail(where, key + ".unit_id", "not in 1..247");
  d->modbus_profile = t["profile"].value_or(std::string());
  const std::string address = t["address"].value_or(std::string());
  drivers::modbus::LinkOptions link;
  if (std::string why; !drivers::modbus::parse_link_address(address, &link, &why)) {
    fail(where, key + ".address", why + ", got \"" + address + "\"");
  }
  if (link.transport == drivers::modbus::Transport::kTcp) {
    d->modbus_transport = "tcp";
    d->modbus_port = link.port;
  } else {
    d->modbus_transport = "rtu";
    out->notes.push_back(section + ": recorded on serial line '" + link.device +
                         "'; the replay serves it on a pseudo-terminal (its path is printed)");
  }
}

// One [master|slave].[pan|tilt] section of the daemon's configuration as a simulated drive.
DriveSpec drive_from_config(const toml::table& config, GimbalRole role, Joint joint,
                            const std::string& where, DaemonReplayRig* out) {
  const std::string gimbal = role == GimbalRole::kMaster ? "master" : "slave";
  const std::string section = gimbal + "." + to_string(joint);
  const std::string key = "config_toml: [" + section + "]";
  const toml::table* t = config.at_path(section).as_table();
  if (t == nullptr) fail(where, key, "missing (replay needs every pan and tilt axis)");
  DriveSpec d;
  d.name = gimbal + "_" + to_string(joint);
  d.gimbal = role;
  d.joint = joint;
  const std::string protocol = (*t)["protocol"].value_or(std::string());
  if (protocol == "canopen") {
    d.protocol = DriveProtocol::kCanopen;
    d.node_id = (*t)["node_id"].value_or(0);
    if (d.node_id < 1 || d.node_id > 127) fail(where, key + ".node_id", "not in 1..127");
    const std::string iface = (*t)["interface"].value_or(std::string());
    if (iface.rfind("udp:", 0) == 0) {
      if (!out->can_hub) {
        try {
          out->can_hub = canopen::parse_hub_address(iface.substr(4));
        } catch (const std::exception& e) {
          fail(where, key + ".interface", e.what());
        }
      }
    } else if (!out->can_hub) {
      out->notes.push_back(section + ": recorded on CAN interface '" + iface +
                           "'; the replay's CAN frames go through the UDP hub: configure the "
                           "daemon's CANopen axes with interface = \"udp:HOST:PORT\"");
    }
  } else if (protocol == "modbus") {
    modbus_link_from_config(*t, section, where, &d, out);
  } else {
    fail(where, key + ".protocol", "expected \"canopen\" or \"modbus\", got \"" + protocol + "\"");
  }
  d.encoder_bits = (*t)["encoder_bits"].value_or(d.encoder_bits);
  if (d.encoder_bits < 8 || d.encoder_bits > 31) fail(where, key + ".encoder_bits", "not in 8..31");
  if (auto v = (*t)["min_deg"].value<double>()) d.min_rad = *v * kRadPerDeg;
  if (auto v = (*t)["max_deg"].value<double>()) d.max_rad = *v * kRadPerDeg;
  if (auto v = (*t)["max_velocity_deg_s"].value<double>()) d.max_velocity_rad_s = *v * kRadPerDeg;
  if (auto v = (*t)["max_acceleration_deg_s2"].value<double>()) {
    d.max_acceleration_rad_s2 = *v * kRadPerDeg;
  }
  // Replayed drives report what was recorded; their following error is never judged.
  d.following_error_window_rad = 2.0 * M_PI;
  return d;
}

}  // namespace

DaemonReplayRig daemon_replay_rig(const nlohmann::json& m, const std::string& where) {
  DaemonReplayRig out;
  const auto text = m.find("config_toml");
  if (text == m.end() || !text->is_string()) fail(where, "config_toml", "missing");
  toml::table config;
  try {
    config = toml::parse(text->get<std::string>(), m.value("config_file", "config_toml"));
  } catch (const toml::parse_error& e) {
    std::ostringstream why;
    why << e.description() << " at line " << e.source().begin.line;
    fail(where, "config_toml", why.str());
  }
  Scenario& s = out.scenario;
  s.source = where;
  s.master.role = GimbalRole::kMaster;
  s.slave.role = GimbalRole::kSlave;
  s.site.latitude_deg = config["site"]["latitude_deg"].value_or(0.0);
  s.site.longitude_deg = config["site"]["longitude_deg"].value_or(0.0);
  s.site.height_m = config["site"]["height_m"].value_or(0.0);

  const auto cameras = m.find("cameras");
  if (cameras == m.end() || !cameras->is_array() || cameras->size() != 2) {
    fail(where, "cameras", "expected the master and the slave camera");
  }
  for (size_t i = 0; i < 2; ++i) {
    const nlohmann::json& c = (*cameras)[i];
    const std::string key = "cameras[" + std::to_string(i) + "]";
    if (!c.is_object()) fail(where, key, "not an object");
    CameraSpec cam;
    cam.name = i == 0 ? "master" : "slave";
    if (c.value("name", "") != cam.name) fail(where, key + ".name", "expected \"" + cam.name + "\"");
    cam.gimbal = i == 0 ? GimbalRole::kMaster : GimbalRole::kSlave;
    cam.width = c.value("width", 0);
    cam.height = c.value("height", 0);
    if (cam.width <= 0 || cam.height <= 0) fail(where, key, "width and height must be positive");
    const std::string format = c.value("pixel_format", "");
    if (format == "Mono8") {
      cam.pixel_format = drivers::PixelFormat::kMono8;
    } else if (format == "BayerRG8") {
      cam.pixel_format = drivers::PixelFormat::kBayerRG8;
    } else {
      fail(where, key + ".pixel_format", "expected Mono8 or BayerRG8, got \"" + format + "\"");
    }
    cam.frame_rate_hz = c.value("fps", 0.0);
    if (!(cam.frame_rate_hz > 0)) fail(where, key + ".fps", "must be positive");
    cam.exposure_s = c.value("exposure_s", cam.exposure_s);
    const std::string device = c.value("device", "");
    if (is_ipv4(device)) {
      cam.address = device;
      cam.serial = i == 0 ? "PTZREPLAY-M" : "PTZREPLAY-S";
    } else {
      cam.address = i == 0 ? kReplayMasterAddress : kReplaySlaveAddress;
      cam.serial = device.empty() ? (i == 0 ? "PTZREPLAY-M" : "PTZREPLAY-S") : device;
      out.notes.push_back(cam.name + " camera: recorded from device '" + device + "', served at " +
                          cam.address + " (serial " + cam.serial + ")");
    }
    s.cameras.push_back(cam);
  }

  // The recording's axis streams, in the daemon's order.
  const auto axes = m.find("axes");
  const std::vector<std::string> expected = {"master_pan", "master_tilt", "slave_pan", "slave_tilt"};
  if (axes == m.end() || !axes->is_array() ||
      (axes->size() != expected.size() && axes->size() != expected.size() + 1)) {
    fail(where, "axes", "expected the four axes master_pan, master_tilt, slave_pan, slave_tilt "
                        "(and slave_zoom)");
  }
  if (axes->size() == expected.size() + 1 &&
      (!(*axes)[expected.size()].is_string() || (*axes)[expected.size()].get<std::string>() != "slave_zoom")) {
    fail(where, "axes[4]", "expected \"slave_zoom\"");
  }
  for (size_t i = 0; i < expected.size(); ++i) {
    if (!(*axes)[i].is_string() || (*axes)[i].get<std::string>() != expected[i]) {
      fail(where, "axes[" + std::to_string(i) + "]", "expected \"" + expected[i] + "\"");
    }
  }
  for (GimbalRole role : {GimbalRole::kMaster, GimbalRole::kSlave}) {
    for (Joint joint : {Joint::kPan, Joint::kTilt}) {
      s.drives.push_back(drive_from_config(config, role, joint, where, &out));
    }
  }
  out.axis_scale.assign(s.drives.size(), 1.0);
  if (axes->size() == expected.size() + 1) {
    // The zoom loop's lens motor ([slave.zoom], Modbus, counts): a zoom drive whose model unit is
    // 2 pi / counts_per_rev counts, so that the simulated Modbus drive reports the recorded counts.
    const std::string key = "config_toml: [slave.zoom]";
    const toml::table* t = config.at_path("slave.zoom").as_table();
    if (t == nullptr) fail(where, key, "missing (the recording has a slave_zoom axis)");
    if ((*t)["protocol"].value_or(std::string()) != "modbus") {
      fail(where, key + ".protocol", "expected \"modbus\" (zoom axes are Modbus lens motors)");
    }
    DriveSpec d;
    d.name = "slave_zoom";
    d.gimbal = GimbalRole::kSlave;
    d.joint = Joint::kZoom;
    modbus_link_from_config(*t, "slave.zoom", where, &d, &out);
    drivers::modbus::RegisterMap map;
    try {
      map = drivers::modbus::load_register_map(
          drivers::modbus::profile_path(modbus::scenario_profile(d.modbus_profile)));
    } catch (const std::exception& e) {
      fail(where, key + ".profile", e.what());
    }
    if (map.counts_per_rev <= 0) fail(where, key + ".profile", "no counts_per_rev");
    const double unit_per_count = 2.0 * M_PI / static_cast<double>(map.counts_per_rev);
    d.min_rad = (*t)["min"].value_or(0.0) * unit_per_count;
    d.max_rad = (*t)["max"].value_or(0.0) * unit_per_count;
    d.max_velocity_rad_s = (*t)["max_velocity_per_s"].value_or(1.0) * unit_per_count;
    d.max_acceleration_rad_s2 = (*t)["max_acceleration_per_s2"].value_or(1.0) * unit_per_count;
    d.following_error_window_rad = 1e6;  // never judged while replaying
    s.drives.push_back(d);
    out.axis_scale.push_back(unit_per_count);
  }
  return out;
}

}  // namespace ptz::sim::recording
