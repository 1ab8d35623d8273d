#include "sim/modbus/modbus_rig.hpp"

#include "sim/device_priority.hpp"

#include <stdexcept>

namespace ptz::sim::modbus {

namespace dm = drivers::modbus;

namespace {
constexpr std::uint32_t kGenericAlarm = 1;
}

std::string scenario_profile(const std::string& name) {
  return name.empty() || name == "generic" ? "plain_position" : name;
}

ModbusRig::ModbusRig(RigSim& rig) : rig_(rig) {
  for (const DriveSpec& d : rig.drive_specs()) {
    if (d.protocol != DriveProtocol::kModbus) continue;
    DriveDynamics* model = rig.drive(d.name);
    if (!model) throw std::runtime_error("ModbusRig: drive '" + d.name + "' has no model");
    const bool tcp = d.modbus_transport != "rtu";
    size_t server = servers_.size();
    if (tcp) {
      for (size_t i = 0; i < entries_.size(); ++i) {
        const DriveSpec* other = nullptr;
        for (const DriveSpec& o : rig.drive_specs()) {
          if (o.name == entries_[i].drive) other = &o;
        }
        if (other && other->modbus_transport != "rtu" && other->modbus_port == d.modbus_port &&
            d.modbus_port != 0) {
          server = entries_[i].server;
        }
      }
    }
    if (server == servers_.size()) {
      ModbusServerOptions so;
      so.transport = tcp ? dm::Transport::kTcp : dm::Transport::kRtu;
      so.port = tcp ? d.modbus_port : 0;
      so.realtime_priority = kDevicePriority;
      servers_.push_back(std::make_unique<ModbusServer>(so));
    }
    ModbusDriveOptions o;
    o.unit_id = d.unit_id;
    o.profile = scenario_profile(d.modbus_profile);
    o.dynamics = model->options();
    try {
      servers_[server]->add_drive(o, model, &rig.mutex());
    } catch (const std::exception& e) {
      throw std::runtime_error("ModbusRig: drive '" + d.name + "': " + e.what());
    }
    entries_.push_back({d.name, d.unit_id, o.profile, server});
  }
}

ModbusRig::~ModbusRig() { stop(); }

void ModbusRig::start() {
  for (size_t i = 0; i < servers_.size(); ++i) {
    try {
      servers_[i]->start();
    } catch (const std::exception& e) {
      std::string drives;
      for (const auto& en : entries_) {
        if (en.server == i) drives += (drives.empty() ? "" : ", ") + en.drive;
      }
      throw std::runtime_error("ModbusRig: cannot serve " + drives + ": " + e.what());
    }
  }
}

void ModbusRig::stop() {
  for (auto& s : servers_) s->stop();
}

std::vector<std::string> ModbusRig::describe() const {
  std::vector<std::string> lines;
  for (const auto& e : entries_) {
    lines.push_back(e.drive + ": modbus unit " + std::to_string(e.unit_id) + " on " +
                    servers_[e.server]->link_options().describe() + " (profile " + e.profile + ")");
  }
  return lines;
}

ModbusServer* ModbusRig::server_of(const std::string& drive_name) {
  for (const auto& e : entries_) {
    if (e.drive == drive_name) return servers_[e.server].get();
  }
  return nullptr;
}

bool ModbusRig::apply_fault(const FaultSpec& fault) {
  for (const auto& e : entries_) {
    if (e.drive != fault.device) continue;
    ModbusServer& server = *servers_[e.server];
    switch (fault.kind) {
      case FaultKind::kModbusTimeout:
        server.silence_for(fault.duration_s, e.unit_id);
        return true;
      case FaultKind::kDriveFault:
      case FaultKind::kEmergency:
        server.with_drive(e.unit_id, [&](ModbusDriveSim& d) {
          std::uint32_t code = fault.code;
          if (code == 0)
            code = d.map().alarms.empty() ? kGenericAlarm : d.map().alarms.begin()->first;
          d.inject_alarm(code);
        });
        return true;
      default:
        return false;
    }
  }
  return false;
}

}  // namespace ptz::sim::modbus
