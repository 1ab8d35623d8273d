#include "sim/canopen/canopen_rig.hpp"

#include <stdexcept>

#include "drivers/canopen/objects.hpp"

namespace ptz::sim::canopen {

namespace dc = drivers::canopen;

CanopenRigOptions parse_hub_address(const std::string& s) {
  const size_t colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == s.size()) {
    throw std::invalid_argument("expected HOST:PORT (e.g. 127.0.0.1:11898), got \"" + s + "\"");
  }
  CanopenRigOptions o;
  o.hub_address = s.substr(0, colon);
  const std::string port = s.substr(colon + 1);
  char* end = nullptr;
  const long p = std::strtol(port.c_str(), &end, 10);
  if (end == port.c_str() || *end != '\0' || p < 0 || p > 65535) {
    throw std::invalid_argument("port must be an integer in [0, 65535], got \"" + port + "\"");
  }
  o.hub_port = static_cast<std::uint16_t>(p);
  return o;
}

CanopenRig::CanopenRig(RigSim& rig, CanopenRigOptions options)
    : rig_(rig), options_(std::move(options)) {
  for (const DriveSpec& d : rig.drive_specs()) {
    if (d.protocol != DriveProtocol::kCanopen) continue;
    DriveDynamics* model = rig.drive(d.name);
    if (!model) throw std::runtime_error("CanopenRig: drive '" + d.name + "' has no model");
    for (const Entry& e : drives_) {
      if (e.node_id == d.node_id) {
        throw std::runtime_error("CanopenRig: drives '" + e.drive + "' and '" + d.name +
                                 "' share node id " + std::to_string(d.node_id));
      }
    }
    drives_.push_back({d.name, d.node_id, model});
  }
}

CanopenRig::~CanopenRig() { stop(); }

void CanopenRig::start() {
  if (drives_.empty() || host_) return;
  try {
    hub_ = std::make_unique<dc::UdpCanHub>(options_.hub_port, options_.hub_address,
                                           options_.device_priority);
  } catch (const std::exception& e) {
    throw std::runtime_error("CANopen UDP hub on " + options_.hub_address + ":" +
                             std::to_string(options_.hub_port) + ": " + e.what() +
                             " (another ptztrack-sim running? use --can-hub HOST:PORT)");
  }
  dc::UdpTransportOptions t;
  t.hub_address = options_.hub_address;
  t.hub_port = hub_->port();
  std::vector<Cia402SlaveOptions> slaves;
  std::vector<DriveDynamics*> models;
  for (const Entry& e : drives_) {
    Cia402SlaveOptions o;
    o.node_id = static_cast<std::uint8_t>(e.node_id);
    o.device_name = "ptztrack-sim CiA 402 servo";
    o.home_switch_rad = 0.0;  // method 19 finds the switch at the mechanical zero
    slaves.push_back(o);
    models.push_back(e.model);
  }
  host_ = std::make_unique<SlaveHost>(std::make_unique<dc::UdpCanTransport>(t), std::move(slaves),
                                      std::move(models), &rig_.mutex(), options_.device_priority);
}

void CanopenRig::stop() {
  host_.reset();  // joins the slaves' thread first: it sends through the hub
  hub_.reset();
}

std::uint16_t CanopenRig::hub_port() const { return hub_ ? hub_->port() : options_.hub_port; }

std::vector<std::string> CanopenRig::describe() const {
  std::vector<std::string> lines;
  for (const Entry& e : drives_) {
    lines.push_back(e.drive + ": canopen node " + std::to_string(e.node_id) + " on udp hub " +
                    options_.hub_address + ":" + std::to_string(hub_port()) + " (CiA 402)");
  }
  return lines;
}

bool CanopenRig::apply_fault(const FaultSpec& fault, double t_s) {
  for (size_t i = 0; i < drives_.size(); ++i) {
    Entry& e = drives_[i];
    if (e.drive != fault.device) continue;
    if (!host_) return false;
    switch (fault.kind) {
      case FaultKind::kDriveFault:
      case FaultKind::kEmergency: {
        const std::uint16_t fallback =
            fault.kind == FaultKind::kDriveFault ? dc::emcy::kOverCurrent : dc::emcy::kGeneric;
        host_->inject_fault(i, fault.code ? static_cast<std::uint16_t>(fault.code) : fallback);
        return true;
      }
      case FaultKind::kHeartbeatLoss:
        host_->with_slave(i, [](Cia402Slave& s) { s.set_silent(true); });
        e.silent_until_s = t_s + fault.duration_s;
        e.reboot = false;
        return true;
      case FaultKind::kDriveReboot:
        host_->with_slave(i, [](Cia402Slave& s) { s.power_off(); });
        e.silent_until_s = t_s + fault.duration_s;
        e.reboot = true;
        return true;
      default:
        return false;
    }
  }
  return false;
}

std::vector<std::string> CanopenRig::tick(double t_s) {
  std::vector<std::string> back;
  for (size_t i = 0; i < drives_.size(); ++i) {
    Entry& e = drives_[i];
    if (e.silent_until_s < 0.0 || t_s < e.silent_until_s || !host_) continue;
    const bool reboot = e.reboot;
    host_->with_slave(i, [reboot](Cia402Slave& s) {
      if (reboot)
        s.power_on();
      else
        s.set_silent(false);
    });
    e.silent_until_s = -1.0;
    back.push_back((reboot ? "drive_booted " : "heartbeat_back ") + e.drive);
  }
  return back;
}

}  // namespace ptz::sim::canopen
