// A simulated Modbus servo drive (or lens motor) and the libmodbus server that puts drives on the
// wire: Modbus TCP on loopback, or Modbus RTU over a pseudo-terminal whose slave side the driver
// opens as its serial device.
//
// ModbusDriveSim: the register map of a profile (drivers/modbus/profiles/*.regmap, the same files
// the driver reads) over a DriveDynamics model. Registers the driver writes act on the model by the
// profile's names: the cmd values enable_on/enable_off/move_start/home_start/quick_stop/
// alarm_reset, the registers position_command, max_velocity, max_acceleration. Feedback registers
// (position_feedback, velocity_feedback, alarm_code and the status bits enabled, in_position,
// fault, homing, homed, quick_stop) are refreshed from the model before every reply.
// Reads or writes of addresses the profile does not define, or writes of read-only registers, get
// exception 0x02 (illegal data address), like a real drive.
//
// ModbusServer: one thread (start()/stop()), select() over the listening socket and its clients
// (TCP) or the pty master (RTU), 1 ms model steps. TCP serves any number of drives by unit id
// (unknown unit: exception 0x0B); RTU serves exactly one drive (one pty per drive; libmodbus's RTU
// server filters by its own slave id). Fault injection, thread-safe, applied to the next requests:
//   kNoReply   the drive stops answering (the master times out);
//   kException the drive answers with a Modbus exception (code given);
//   kGarbage   a reply of the right length that is corrupt (TCP: wrong transaction id; RTU: CRC);
//   kNoise     random bytes of random length instead of a reply;
//   kDropLink  TCP: every connection is closed and the port refuses connections for hold_s;
//              RTU: the line goes silent for hold_s (a pulled RS-485 cable has no connection).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "drivers/lifecycle.hpp"
#include "drivers/modbus/modbus_link.hpp"
#include "drivers/modbus/register_map.hpp"
#include "sim/drive_dynamics.hpp"

typedef struct _modbus modbus_t;
typedef struct _modbus_mapping_t modbus_mapping_t;

namespace ptz::sim::modbus {

using drivers::TimeNs;

struct ModbusDriveOptions {
  int unit_id = 1;
  // The register map. When `map.name` is empty, `profile` (a shipped profile name or a path ending
  // in .regmap) is loaded.
  std::string profile = "plain_position";
  drivers::modbus::RegisterMap map;
  DriveDynamicsOptions dynamics;
  double homing_velocity_rad_s = 0.5;
  // Alarm code reported for a following-error / hard-limit fault of the model (0: the profile's
  // first alarm whose text mentions "following", else 0xFF).
  std::uint32_t following_error_alarm = 0;
  std::uint32_t hard_limit_alarm = 0xFE;
  void check() const;  // throws std::invalid_argument naming the field
};

class ModbusDriveSim {
 public:
  // `external`: drive this model (owned and stepped by someone else, e.g. RigSim) instead of an own
  // one; the caller then serialises access (ModbusServer locks the mutex it is given).
  explicit ModbusDriveSim(ModbusDriveOptions options, DriveDynamics* external = nullptr);
  ~ModbusDriveSim();
  ModbusDriveSim(const ModbusDriveSim&) = delete;
  ModbusDriveSim& operator=(const ModbusDriveSim&) = delete;

  int unit_id() const { return options_.unit_id; }
  const drivers::modbus::RegisterMap& map() const { return map_; }
  DriveDynamics& dynamics() { return *dyn_; }
  const DriveDynamics& dynamics() const { return *dyn_; }
  bool owns_dynamics() const { return owned_ != nullptr; }
  modbus_mapping_t* mapping() { return mapping_; }

  // 0 when the request may be served, else the Modbus exception code to answer with.
  int check_read(bool input, std::uint16_t address, int count) const;
  int check_write(std::uint16_t address, int count) const;
  // Steps an owned model by dt (no-op for an external one) and refreshes the feedback registers.
  void advance(double dt_s);
  void refresh_registers();
  // Acts on registers [address, address + count) just written into the mapping.
  void on_written(std::uint16_t address, int count);

  // Fault injection: a drive alarm (amplifier fault) with this code; alarm_reset clears it.
  void inject_alarm(std::uint32_t code);
  std::uint32_t alarm_code() const { return alarm_; }
  bool homed() const { return homed_; }
  bool homing() const { return homing_; }
  std::uint64_t writes() const { return writes_; }

 private:
  const drivers::modbus::RegisterSpec* reg(const char* name) const {
    return map_.find_register(name);
  }
  void set_reg(const drivers::modbus::RegisterSpec* spec, std::int64_t raw);
  std::int64_t get_reg(const drivers::modbus::RegisterSpec& spec) const;
  std::uint16_t* words_of(const drivers::modbus::RegisterSpec& spec) const;
  void run_command(const drivers::modbus::CommandSpec& cmd);
  void start_move();
  double si_of(const drivers::modbus::RegisterSpec& spec) const;

  ModbusDriveOptions options_;
  drivers::modbus::RegisterMap map_;
  std::unique_ptr<DriveDynamics> owned_;
  DriveDynamics* dyn_ = nullptr;
  modbus_mapping_t* mapping_ = nullptr;
  int holding_start_ = 0, input_start_ = 0;
  std::vector<std::uint8_t> holding_defined_, holding_writable_, input_defined_;
  double profile_velocity_ = 0.0, profile_acceleration_ = 0.0;
  double target_rad_ = 0.0;
  bool quick_stopped_ = false;
  bool homing_ = false, homed_ = false;
  std::uint32_t alarm_ = 0;
  std::uint64_t writes_ = 0;
};

enum class ModbusFault { kNone, kNoReply, kException, kGarbage, kNoise, kDropLink };
const char* to_string(ModbusFault fault);

struct ModbusServerOptions {
  drivers::modbus::Transport transport = drivers::modbus::Transport::kTcp;
  std::string host = "127.0.0.1";
  int port = 0;            // TCP; 0 picks a free port (see port())
  double step_s = 0.001;   // model step / select period
  std::uint64_t seed = 1;  // noise bytes
  // SCHED_FIFO priority of the server thread where permitted (0: none); ModbusRig gives it
  // sim::kDevicePriority.
  int realtime_priority = 0;
  void check() const;
};

struct ServerCounters {
  std::uint64_t requests = 0, replies = 0, exceptions = 0, faults_applied = 0;
  std::uint64_t connections = 0;
};

class ModbusServer {
 public:
  explicit ModbusServer(ModbusServerOptions options);
  ~ModbusServer();  // stops
  ModbusServer(const ModbusServer&) = delete;
  ModbusServer& operator=(const ModbusServer&) = delete;

  // Before start(). `external_mutex` (with an external model) is locked around every access.
  ModbusDriveSim& add_drive(ModbusDriveOptions options, DriveDynamics* external = nullptr,
                            std::mutex* external_mutex = nullptr);
  // Opens the socket or the pty and starts the thread. Throws std::runtime_error on failure.
  void start();
  void stop();  // idempotent; joins the thread
  bool running() const { return running_; }

  int port() const { return port_; }                            // TCP: the bound port
  const std::string& device_path() const { return pty_path_; }  // RTU: the pty slave path
  // Link options a driver uses to reach this server.
  drivers::modbus::LinkOptions link_options() const;

  // Fault injection for the next `count` requests (< 0: until clear_fault()).
  void inject(ModbusFault fault, int count = -1, int exception_code = 0x04);
  void drop_link(double hold_s);
  // The server reads requests but answers none for duration_s (scenario fault "Modbus timeout"):
  // all units (unit_id 0) or only the drive with unit_id.
  void silence_for(double duration_s, int unit_id = 0);
  void clear_fault();

  // Runs fn(drive) for the drive with `unit_id` under the right lock; throws if there is none.
  template <typename Fn>
  auto with_drive(int unit_id, Fn&& fn) {
    Slot& slot = slot_of(unit_id);
    std::unique_lock lock(*slot.mutex);
    return fn(*slot.drive);
  }
  ServerCounters counters() const;

 private:
  struct Slot {
    std::unique_ptr<ModbusDriveSim> drive;
    std::mutex* mutex = nullptr;
  };
  Slot& slot_of(int unit_id);
  void run();
  void open_listener();
  void close_listener();
  void serve_request(int fd, const std::uint8_t* query, int length);
  void send_corrupt_reply(int fd, const std::uint8_t* query, int length);
  void send_noise(int fd);

  ModbusServerOptions options_;
  std::vector<Slot> slots_;
  std::mutex own_mutex_;  // for drives with their own model
  modbus_t* ctx_ = nullptr;
  int listen_fd_ = -1;
  int pty_master_ = -1, pty_slave_hold_ = -1;
  std::string pty_path_;
  int port_ = 0;
  int wake_[2] = {-1, -1};
  std::vector<int> clients_;
  std::thread thread_;
  std::atomic<bool> running_{false};
  std::atomic<bool> stop_{false};

  mutable std::mutex fault_mutex_;
  ModbusFault fault_ = ModbusFault::kNone;
  int fault_count_ = 0;
  int exception_code_ = 0x04;
  TimeNs silent_until_ns_ = 0;
  std::vector<std::pair<int, TimeNs>> unit_silent_until_ns_;
  bool drop_pending_ = false;
  std::mt19937_64 rng_;
  ServerCounters counters_;
};

}  // namespace ptz::sim::modbus
