// A simulated CiA 402 servo drive on a CANopen bus: NMT slave, SDO server over its object
// dictionary, PDO mapping as configured by the master (synchronous RPDOs applied at SYNC,
// synchronous TPDOs sent on SYNC), heartbeat producer and consumer, EMCY on faults, the CiA 402
// power state machine, profile position, cyclic synchronous position (set-points interpolated over
// the SYNC period) and homing (methods 19: to the home switch, 37: on the current position), with
// the motion of a DriveDynamics model.
//
// Time is passed in (TimeNs): the same object runs on the virtual clock (tests call on_frame() /
// advance() directly) or in real time in a SlaveHost thread over a CanTransport.
//
// Heartbeat loss: when 0x1016 sub 1 names a producer (the master) and its heartbeat has been heard
// once, silence longer than the configured time sends EMCY 0x8130 and makes the drive quick-stop
// (fault reaction) into Fault. Detection happens within 1 ms of the deadline in a SlaveHost.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "drivers/canopen/cia402.hpp"
#include "drivers/canopen/transport.hpp"
#include "sim/canopen/object_dictionary.hpp"
#include "sim/drive_dynamics.hpp"

namespace ptz::sim::canopen {

using drivers::TimeNs;
using drivers::canopen::Cia402State;
using drivers::canopen::NmtState;

struct Cia402SlaveOptions {
  std::uint8_t node_id = 1;
  DriveDynamicsOptions dynamics;
  double home_switch_rad = 0.0;  // mechanical position of the home switch (method 19)
  std::string device_name = "ptztrack-sim CiA 402 servo";
  std::uint32_t vendor_id = 0x00505A54;  // "PTZ"
  void check() const;  // throws std::invalid_argument naming the field
};

// Things a test or the ground-truth writer wants to know, with their times.
struct SlaveEvents {
  std::optional<TimeNs> heartbeat_lost_at;   // consumer deadline passed (detected)
  std::optional<TimeNs> stopped_at;          // motion at rest after that quick stop
  std::uint64_t emcy_sent = 0;
  std::uint64_t syncs = 0;
  std::uint64_t rpdos = 0;
  std::uint64_t tpdos = 0;
  std::uint16_t last_emcy = 0;
};

class Cia402Slave {
 public:
  // `external`: drive this model (owned and stepped by someone else, e.g. RigSim, whose mutex the
  // caller then holds around every call) instead of an own one built from options.dynamics; the
  // object dictionary is then built from external->options().
  explicit Cia402Slave(const Cia402SlaveOptions& options, TimeNs now = 0,
                       DriveDynamics* external = nullptr);

  // A frame seen on the bus at `now`; replies/PDOs/EMCYs are appended to `out`.
  void on_frame(const drivers::canopen::CanFrame& frame, TimeNs now,
                std::vector<drivers::canopen::CanFrame>* out);
  // Advances motion and timers to `now` (heartbeats, consumer deadline, homing, fault reaction).
  void advance(TimeNs now, std::vector<drivers::canopen::CanFrame>* out);

  // Fault injection: a drive fault with this EMCY code (e.g. over-current 0x2310).
  void inject_fault(std::uint16_t emcy_code, TimeNs now, std::vector<drivers::canopen::CanFrame>* out);
  // Fault injection: the drive stops producing heartbeats (and everything else) while true.
  void set_silent(bool silent) { silent_ = silent; }
  // Fault injection: the drive's power goes off (silent, motor disabled) and, at power_on(), comes
  // back as after a power cycle: boot-up message, pre-operational, Switch on disabled, the object
  // dictionary at its defaults (no PDO mapping, no heartbeat producer).
  void power_off();
  void power_on();

  std::uint8_t node_id() const { return options_.node_id; }
  NmtState nmt_state() const { return nmt_; }
  Cia402State drive_state() const { return state_; }
  std::int8_t mode_display() const { return mode_display_; }
  const DriveDynamics& dynamics() const { return *dyn_; }
  bool owns_dynamics() const { return owned_ != nullptr; }
  bool silent() const { return silent_; }
  const SlaveEvents& events() const { return events_; }
  ObjectDictionary& object_dictionary() { return od_; }
  double counts_per_rad() const { return dyn_->counts_per_rad(); }

 private:
  void boot(TimeNs now, std::vector<drivers::canopen::CanFrame>* out, bool reset_application);
  void build_object_dictionary();
  drivers::canopen::SdoAbort check_write(ObjectAddress at, ObjectDictionary::Entry& entry);
  void on_sync(TimeNs now, std::vector<drivers::canopen::CanFrame>* out);
  void on_rpdo(int pdo, const drivers::canopen::CanFrame& frame, TimeNs now,
               std::vector<drivers::canopen::CanFrame>* out);
  void apply_rpdo(int pdo, std::span<const std::uint8_t> data);
  void process_controlword(TimeNs now, std::vector<drivers::canopen::CanFrame>* out);
  void enter_fault(std::uint16_t code, std::uint8_t error_register, TimeNs now,
                   std::vector<drivers::canopen::CanFrame>* out);
  void update_actuals();
  std::uint16_t statusword() const;
  void send_tpdos(std::vector<drivers::canopen::CanFrame>* out);
  void step_to(TimeNs now);
  double rad(std::int64_t counts) const { return static_cast<double>(counts) / counts_per_rad(); }
  std::int64_t clip_to_limits(std::int64_t counts);

  Cia402SlaveOptions options_;
  std::unique_ptr<DriveDynamics> owned_;  // null with an external model
  DriveDynamics* dyn_ = nullptr;
  ObjectDictionary od_;
  SdoServer sdo_;
  NmtState nmt_ = NmtState::kBootUp;
  Cia402State state_ = Cia402State::kNotReadyToSwitchOn;
  std::int8_t mode_display_ = 0;
  TimeNs last_step_ = 0;
  TimeNs next_heartbeat_ = 0;
  TimeNs last_sync_ = -1;
  std::optional<TimeNs> master_heard_;  // last heartbeat of the consumed producer
  bool heartbeat_lost_ = false;
  bool silent_ = false;
  bool power_cycled_ = false;  // the next boot rebuilds the object dictionary
  std::uint16_t last_controlword_ = 0;
  bool setpoint_ack_ = false;
  bool internal_limit_ = false;
  bool homing_active_ = false, homing_attained_ = false, homing_error_ = false;
  bool fault_stopping_ = false;
  std::vector<std::vector<std::uint8_t>> pending_rpdo_;  // synchronous RPDO data awaiting SYNC
  std::vector<std::uint8_t> sync_counter_;  // per TPDO: SYNCs since last sent
  SlaveEvents events_;
};

// Runs slaves in real time on their own thread over a transport (UDP hub or SocketCAN).
class SlaveHost {
 public:
  // realtime_priority: SCHED_FIFO priority of the host thread (0: normal), as CanopenBusOptions.
  SlaveHost(std::unique_ptr<drivers::canopen::CanTransport> transport,
            std::vector<Cia402SlaveOptions> slaves, int realtime_priority = 0);
  // Slaves over external models (one per slave, e.g. RigSim's drives), all serialised by the
  // owner's `external_mutex`, which the host then uses as its own lock.
  SlaveHost(std::unique_ptr<drivers::canopen::CanTransport> transport,
            std::vector<Cia402SlaveOptions> slaves, std::vector<DriveDynamics*> external,
            std::mutex* external_mutex, int realtime_priority = 0);
  ~SlaveHost();
  SlaveHost(const SlaveHost&) = delete;
  SlaveHost& operator=(const SlaveHost&) = delete;

  std::size_t size() const { return slaves_.size(); }
  // Runs `fn(slave)` on slave i under the host's lock (inspection, fault injection).
  template <typename Fn>
  auto with_slave(std::size_t i, Fn&& fn) {
    std::lock_guard lock(*mutex_);
    return fn(*slaves_.at(i));
  }
  void inject_fault(std::size_t i, std::uint16_t emcy_code);

 private:
  void run();
  std::unique_ptr<drivers::canopen::CanTransport> transport_;
  std::vector<std::unique_ptr<Cia402Slave>> slaves_;
  std::mutex own_mutex_;
  std::mutex* mutex_;  // &own_mutex_, or the external models' owner's mutex
  std::atomic<bool> stop_{false};
  int realtime_priority_ = 0;
  std::thread thread_;
};

}  // namespace ptz::sim::canopen
