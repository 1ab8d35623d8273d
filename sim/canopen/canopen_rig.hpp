// Puts every CANopen drive of a scenario on the wire for ptztrack-sim: one UdpCanHub (the "bus",
// one struct can_frame per UDP datagram, drivers/canopen/udp_transport.hpp) and one SlaveHost
// running a CiA 402 slave per `[drives.X]` with protocol canopen, by its node id. The slaves move
// RigSim's DriveDynamics under RigSim's mutex: what the protocol commands is what the cameras
// render and the truth file records (one model per drive).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "drivers/canopen/udp_transport.hpp"
#include "sim/canopen/cia402_slave.hpp"
#include "sim/device_priority.hpp"
#include "sim/rig_sim.hpp"

namespace ptz::sim::canopen {

struct CanopenRigOptions {
  std::string hub_address = drivers::canopen::kDefaultUdpHubAddress;  // 127.0.0.1
  std::uint16_t hub_port = drivers::canopen::kDefaultUdpHubPort;      // 11898; 0: ephemeral
  // SCHED_FIFO priority of the hub and the drives' thread where permitted (0: none).
  int device_priority = kDevicePriority;
};

// "HOST:PORT" -> options; throws std::invalid_argument saying what is wrong.
CanopenRigOptions parse_hub_address(const std::string& host_port);

class CanopenRig {
 public:
  // Creates nothing on the wire yet. Throws std::runtime_error naming the drive on a bad spec.
  CanopenRig(RigSim& rig, CanopenRigOptions options = {});
  ~CanopenRig();
  bool empty() const { return drives_.empty(); }
  // Binds the hub and starts the slaves. Throws std::runtime_error naming the address on failure.
  void start();
  void stop();
  std::uint16_t hub_port() const;

  // One line per drive: "master_pan: canopen node 1 on udp hub 127.0.0.1:11898 (CiA 402)".
  std::vector<std::string> describe() const;
  // Applies a scenario fault to a CANopen drive at scenario time t_s: kDriveFault / kEmergency
  // latch a fault and send EMCY (code, or 0x2310 over-current / 0x1000 generic); kHeartbeatLoss
  // silences the slave (no heartbeat, no replies) until t_s + duration_s (see tick()); kDriveReboot
  // powers it off until then, and it boots as after a power cycle.
  // Returns false when `fault.device` is not a CANopen drive or the kind does not apply.
  bool apply_fault(const FaultSpec& fault, double t_s);
  // Ends silences whose time has come; returns an event per drive that came back
  // ("heartbeat_back DRIVE", "drive_booted DRIVE").
  std::vector<std::string> tick(double t_s);
  SlaveHost* host() { return host_.get(); }

 private:
  struct Entry {
    std::string drive;
    int node_id = 0;
    DriveDynamics* model = nullptr;
    double silent_until_s = -1.0;  // < 0: not silenced
    bool reboot = false;           // the silence is a power cycle: the drive boots at its end
  };
  RigSim& rig_;
  CanopenRigOptions options_;
  std::vector<Entry> drives_;
  std::unique_ptr<drivers::canopen::UdpCanHub> hub_;
  std::unique_ptr<SlaveHost> host_;
};

}  // namespace ptz::sim::canopen
