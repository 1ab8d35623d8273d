#include "sim/modbus/modbus_drive.hpp"

#include "drivers/canopen/transport.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numbers>
#include <stdexcept>

namespace ptz::sim::modbus {

namespace dm = drivers::modbus;

namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr int kIllegalFunction = MODBUS_EXCEPTION_ILLEGAL_FUNCTION;
constexpr int kIllegalAddress = MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS;
constexpr int kGatewayTarget = MODBUS_EXCEPTION_GATEWAY_TARGET;
constexpr std::uint32_t kUnknownFollowingAlarm = 0xFF;
constexpr int kListenBacklog = 8;
// The server's own read timeouts for a request that arrives in pieces (never block the thread).
constexpr std::uint32_t kIndicationTimeoutUs = 50'000;
constexpr std::uint32_t kServerByteTimeoutUs = 50'000;
constexpr int kMaxNoiseBytes = 24;
constexpr std::uint16_t kTransactionIdCorruption = 0x5A5A;

TimeNs now_ns() { return dm::steady_now_ns(); }

// CRC-16/MODBUS (polynomial 0xA001 reflected, initial 0xFFFF), low byte first on the wire.
std::uint16_t crc16_modbus(const std::uint8_t* data, size_t n) {
  std::uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    crc ^= data[i];
    for (int b = 0; b < 8; ++b)
      crc = (crc & 1u) ? static_cast<std::uint16_t>((crc >> 1) ^ 0xA001u)
                       : static_cast<std::uint16_t>(crc >> 1);
  }
  return crc;
}

void write_all(int fd, const std::uint8_t* data, size_t n) {
  while (n > 0) {
    const ssize_t w = ::write(fd, data, n);
    if (w <= 0) return;  // peer gone or buffer full: a lost reply, as on a real line
    data += w;
    n -= static_cast<size_t>(w);
  }
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// ModbusDriveSim

void ModbusDriveOptions::check() const {
  if (unit_id < 1 || unit_id > 247) {
    throw std::invalid_argument("ModbusDriveOptions.unit_id: must be in 1..247");
  }
  if (map.name.empty() && profile.empty()) {
    throw std::invalid_argument("ModbusDriveOptions.profile: empty and no map given");
  }
  if (!(homing_velocity_rad_s > 0.0)) {
    throw std::invalid_argument("ModbusDriveOptions.homing_velocity_rad_s: must be > 0");
  }
  dynamics.check();
}

ModbusDriveSim::ModbusDriveSim(ModbusDriveOptions options, DriveDynamics* external)
    : options_(std::move(options)) {
  options_.check();
  if (!options_.map.name.empty()) {
    map_ = options_.map;
  } else {
    const std::string& p = options_.profile;
    const bool is_path = p.size() > 7 && p.compare(p.size() - 7, 7, ".regmap") == 0;
    map_ = dm::load_register_map(is_path ? p : dm::profile_path(p));
  }
  if (external) {
    dyn_ = external;
  } else {
    owned_ = std::make_unique<DriveDynamics>(options_.dynamics);
    dyn_ = owned_.get();
  }
  if (options_.following_error_alarm == 0) {
    options_.following_error_alarm = kUnknownFollowingAlarm;
    for (const auto& [code, text] : map_.alarms) {
      if (text.find("following") != std::string::npos) {
        options_.following_error_alarm = code;
        break;
      }
    }
  }
  int h_lo = 0x10000, h_hi = -1, i_lo = 0x10000, i_hi = -1;
  for (const auto& r : map_.registers) {
    int& lo = r.is_input() ? i_lo : h_lo;
    int& hi = r.is_input() ? i_hi : h_hi;
    lo = std::min(lo, static_cast<int>(r.address));
    hi = std::max(hi, r.address + r.words - 1);
  }
  holding_start_ = h_hi >= 0 ? h_lo : 0;
  input_start_ = i_hi >= 0 ? i_lo : 0;
  const int nb_holding = h_hi >= 0 ? h_hi - h_lo + 1 : 0;
  const int nb_input = i_hi >= 0 ? i_hi - i_lo + 1 : 0;
  mapping_ = modbus_mapping_new_start_address(
      0, 0, 0, 0, static_cast<unsigned>(holding_start_), static_cast<unsigned>(nb_holding),
      static_cast<unsigned>(input_start_), static_cast<unsigned>(nb_input));
  if (!mapping_) throw std::runtime_error("ModbusDriveSim: cannot allocate the register mapping");
  holding_defined_.assign(static_cast<size_t>(nb_holding), 0);
  holding_writable_.assign(static_cast<size_t>(nb_holding), 0);
  input_defined_.assign(static_cast<size_t>(nb_input), 0);
  for (const auto& r : map_.registers) {
    for (int w = 0; w < r.words; ++w) {
      if (r.is_input()) {
        input_defined_[static_cast<size_t>(r.address + w - input_start_)] = 1;
      } else {
        const auto i = static_cast<size_t>(r.address + w - holding_start_);
        holding_defined_[i] = 1;
        holding_writable_[i] = r.writable() ? 1 : 0;
      }
    }
  }
  target_rad_ = dyn_->measured_position_rad();
  if (const auto* cmd = reg("position_command")) {
    set_reg(cmd, dm::to_raw(*cmd, target_rad_).value_or(0));
  }
  refresh_registers();
}

ModbusDriveSim::~ModbusDriveSim() {
  if (mapping_) modbus_mapping_free(mapping_);
}

std::uint16_t* ModbusDriveSim::words_of(const dm::RegisterSpec& spec) const {
  return spec.is_input() ? mapping_->tab_input_registers + (spec.address - input_start_)
                         : mapping_->tab_registers + (spec.address - holding_start_);
}

void ModbusDriveSim::set_reg(const dm::RegisterSpec* spec, std::int64_t raw) {
  if (!spec) return;
  raw = std::clamp(raw, spec->min_raw(), spec->max_raw());
  dm::encode_raw(*spec, raw, words_of(*spec));
}

std::int64_t ModbusDriveSim::get_reg(const dm::RegisterSpec& spec) const {
  return dm::decode_raw(spec, words_of(spec));
}

double ModbusDriveSim::si_of(const dm::RegisterSpec& spec) const {
  return dm::to_si(spec, get_reg(spec));
}

int ModbusDriveSim::check_read(bool input, std::uint16_t address, int count) const {
  const auto& defined = input ? input_defined_ : holding_defined_;
  const int start = input ? input_start_ : holding_start_;
  for (int a = address; a < address + count; ++a) {
    const int i = a - start;
    if (i < 0 || i >= static_cast<int>(defined.size()) || !defined[static_cast<size_t>(i)]) {
      return kIllegalAddress;
    }
  }
  return 0;
}

int ModbusDriveSim::check_write(std::uint16_t address, int count) const {
  for (int a = address; a < address + count; ++a) {
    const int i = a - holding_start_;
    if (i < 0 || i >= static_cast<int>(holding_writable_.size()) ||
        !holding_writable_[static_cast<size_t>(i)]) {
      return kIllegalAddress;
    }
  }
  return 0;
}

void ModbusDriveSim::advance(double dt_s) {
  if (owned_ && dt_s > 0.0) owned_->step(dt_s);
  refresh_registers();
}

void ModbusDriveSim::refresh_registers() {
  DriveDynamics& d = *dyn_;
  if (d.fault() != DriveFault::kNone && alarm_ == 0) {
    alarm_ = d.fault() == DriveFault::kHardLimit ? options_.hard_limit_alarm
                                                 : options_.following_error_alarm;
  }
  if (homing_ && d.target_reached()) {
    d.set_encoder_position(0.0);  // the home position is the encoder zero
    homing_ = false;
    homed_ = true;
  }
  if (quick_stopped_ && !d.quick_stopping()) quick_stopped_ = false;
  const double measured = d.measured_position_rad();
  if (const auto* r = reg("position_feedback")) {
    set_reg(r, std::llround(measured / kTwoPi * r->raw_per_rev));
  }
  if (const auto* r = reg("velocity_feedback")) {
    const double v = d.velocity_rad_s();
    set_reg(r, std::llround(r->raw_per_rev > 0.0 ? v / kTwoPi * r->raw_per_rev : v));
  }
  set_reg(reg("alarm_code"), alarm_);
  // Status bits, OR-ed into their registers.
  const bool fault = d.fault() != DriveFault::kNone || alarm_ != 0;
  std::vector<std::pair<const dm::RegisterSpec*, std::uint32_t>> values;
  for (const auto& b : map_.bits) {
    bool on = false;
    if (b.name == "enabled")
      on = d.enabled() && !fault;
    else if (b.name == "in_position")
      on = d.enabled() && !homing_ && d.target_reached();
    else if (b.name == "fault")
      on = fault;
    else if (b.name == "homing")
      on = homing_;
    else if (b.name == "homed")
      on = homed_;
    else if (b.name == "quick_stop")
      on = quick_stopped_;
    const dm::RegisterSpec* r = reg(b.register_name.c_str());
    auto it = std::find_if(values.begin(), values.end(), [&](auto& v) { return v.first == r; });
    if (it == values.end()) {
      values.emplace_back(r, 0u);
      it = values.end() - 1;
    }
    if (on) it->second |= b.mask;
  }
  for (const auto& [r, v] : values) set_reg(r, v);
}

void ModbusDriveSim::start_move() {
  DriveDynamics& d = *dyn_;
  if (!d.enabled() || d.fault() != DriveFault::kNone) return;
  if (quick_stopped_) return;  // re-enable first, as on a real drive
  homing_ = false;
  d.move_to(target_rad_, profile_velocity_, profile_acceleration_);
}

void ModbusDriveSim::run_command(const dm::CommandSpec& cmd) {
  DriveDynamics& d = *dyn_;
  if (cmd.name == "enable_on") {
    if (quick_stopped_ || d.quick_stopping()) {
      d.set_enabled(false);  // leave the quick-stop hold
      quick_stopped_ = false;
    }
    d.set_enabled(true);
  } else if (cmd.name == "enable_off") {
    d.set_enabled(false);
    homing_ = false;
  } else if (cmd.name == "move_start") {
    start_move();
  } else if (cmd.name == "home_start") {
    if (d.enabled() && d.fault() == DriveFault::kNone && !quick_stopped_) {
      // Drive to the mechanical zero (the home switch), then call it encoder zero.
      const double mechanical_zero_in_encoder = d.measured_position_rad() - d.true_position_rad();
      homing_ = true;
      homed_ = false;
      d.move_to(mechanical_zero_in_encoder, options_.homing_velocity_rad_s, 0.0);
    }
  } else if (cmd.name == "quick_stop") {
    d.quick_stop();
    quick_stopped_ = true;
    homing_ = false;
  } else if (cmd.name == "alarm_reset") {
    d.clear_fault();
    alarm_ = 0;
    // Enable follows the enable register's level after a reset.
    bool enable_level = false;
    if (const auto* on = map_.find_command("enable_on")) {
      if (const auto* r = reg(on->register_name.c_str())) enable_level = get_reg(*r) == on->value;
    }
    d.set_enabled(false);
    if (enable_level) d.set_enabled(true);
  }
}

void ModbusDriveSim::on_written(std::uint16_t address, int count) {
  ++writes_;
  const int end = address + count;
  for (const auto& r : map_.registers) {
    if (r.is_input() || r.address >= end || r.address + r.words <= address) continue;
    if (r.name == "position_command") {
      target_rad_ = si_of(r);
      if (!map_.find_command("move_start")) start_move();
    } else if (r.name == "max_velocity") {
      profile_velocity_ = si_of(r);
    } else if (r.name == "max_acceleration") {
      profile_acceleration_ = si_of(r);
    }
    const std::int64_t value = get_reg(r);
    for (const auto& cmd : map_.commands) {
      if (cmd.register_name == r.name && cmd.value == value) run_command(cmd);
    }
  }
  refresh_registers();
}

void ModbusDriveSim::inject_alarm(std::uint32_t code) {
  dyn_->inject_fault();
  alarm_ = code;
  refresh_registers();
}

// ------------------------------------------------------------------------------------------------
// ModbusServer

const char* to_string(ModbusFault fault) {
  switch (fault) {
    case ModbusFault::kNone:
      return "none";
    case ModbusFault::kNoReply:
      return "no_reply";
    case ModbusFault::kException:
      return "exception";
    case ModbusFault::kGarbage:
      return "garbage";
    case ModbusFault::kNoise:
      return "noise";
    case ModbusFault::kDropLink:
      return "drop_link";
  }
  return "invalid";
}

void ModbusServerOptions::check() const {
  if (transport == dm::Transport::kTcp && (port < 0 || port > 65535)) {
    throw std::invalid_argument("ModbusServerOptions.port: must be in 0..65535");
  }
  if (!(step_s > 0.0 && step_s <= 0.1)) {
    throw std::invalid_argument("ModbusServerOptions.step_s: must be in (0, 0.1]");
  }
}

ModbusServer::ModbusServer(ModbusServerOptions options)
    : options_(std::move(options)), rng_(options_.seed) {
  options_.check();
}

ModbusServer::~ModbusServer() { stop(); }

ModbusDriveSim& ModbusServer::add_drive(ModbusDriveOptions options, DriveDynamics* external,
                                        std::mutex* external_mutex) {
  if (running_) throw std::logic_error("ModbusServer::add_drive after start()");
  for (const auto& s : slots_) {
    if (s.drive->unit_id() == options.unit_id) {
      throw std::invalid_argument("ModbusServer: unit id " + std::to_string(options.unit_id) +
                                  " added twice");
    }
  }
  if (options_.transport == dm::Transport::kRtu && !slots_.empty()) {
    throw std::invalid_argument("ModbusServer: an RTU server (one pty) serves exactly one drive");
  }
  if (external && !external_mutex) {
    throw std::invalid_argument("ModbusServer: an external model needs its mutex");
  }
  Slot slot;
  slot.drive = std::make_unique<ModbusDriveSim>(std::move(options), external);
  slot.mutex = external ? external_mutex : &own_mutex_;
  slots_.push_back(std::move(slot));
  return *slots_.back().drive;
}

ModbusServer::Slot& ModbusServer::slot_of(int unit_id) {
  for (auto& s : slots_) {
    if (s.drive->unit_id() == unit_id) return s;
  }
  throw std::out_of_range("ModbusServer: no drive with unit id " + std::to_string(unit_id));
}

dm::LinkOptions ModbusServer::link_options() const {
  dm::LinkOptions o;
  o.transport = options_.transport;
  if (options_.transport == dm::Transport::kTcp) {
    o.host = options_.host;
    o.port = port_;
  } else {
    o.device = pty_path_;
  }
  return o;
}

void ModbusServer::open_listener() {
  // Own socket (not modbus_tcp_listen) to bind port 0 and to reopen after a dropped link.
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0)
    throw std::runtime_error(std::string("ModbusServer: socket: ") + strerror(errno));
  const int yes = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port_));
  if (::inet_pton(AF_INET, options_.host.c_str(), &addr.sin_addr) != 1) {
    close_listener();
    throw std::runtime_error("ModbusServer: host '" + options_.host + "' is not an IPv4 address");
  }
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::listen(listen_fd_, kListenBacklog) != 0) {
    const int err = errno;
    close_listener();
    throw std::runtime_error("ModbusServer: cannot listen on " + options_.host + ":" +
                             std::to_string(port_) + ": " + strerror(err));
  }
  socklen_t len = sizeof(addr);
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
}

void ModbusServer::close_listener() {
  if (listen_fd_ >= 0) ::close(listen_fd_);
  listen_fd_ = -1;
}

void ModbusServer::start() {
  if (running_) return;
  if (slots_.empty()) throw std::logic_error("ModbusServer::start without drives");
  if (::pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) {
    throw std::runtime_error(std::string("ModbusServer: pipe: ") + strerror(errno));
  }
  if (options_.transport == dm::Transport::kTcp) {
    port_ = options_.port;
    open_listener();
    ctx_ = modbus_new_tcp(options_.host.c_str(), port_);
  } else {
    pty_master_ = ::posix_openpt(O_RDWR | O_NOCTTY);
    if (pty_master_ < 0 || ::grantpt(pty_master_) != 0 || ::unlockpt(pty_master_) != 0) {
      throw std::runtime_error(std::string("ModbusServer: cannot create a pty: ") +
                               strerror(errno));
    }
    char name[128];
    if (::ptsname_r(pty_master_, name, sizeof(name)) != 0) {
      throw std::runtime_error("ModbusServer: ptsname failed");
    }
    pty_path_ = name;
    // Hold the slave open (raw, no echo) so the master never sees a hang-up between driver opens.
    pty_slave_hold_ = ::open(name, O_RDWR | O_NOCTTY | O_CLOEXEC);
    if (pty_slave_hold_ < 0) {
      throw std::runtime_error("ModbusServer: cannot open " + pty_path_ + ": " + strerror(errno));
    }
    termios tio{};
    ::tcgetattr(pty_slave_hold_, &tio);
    ::cfmakeraw(&tio);
    ::tcsetattr(pty_slave_hold_, TCSANOW, &tio);
    ::fcntl(pty_master_, F_SETFL, ::fcntl(pty_master_, F_GETFL) | O_NONBLOCK);
    ctx_ = modbus_new_rtu(name, 115200, 'N', 8, 1);
    if (ctx_) {
      modbus_set_slave(ctx_, slots_.front().drive->unit_id());
      modbus_set_socket(ctx_, pty_master_);
    }
  }
  if (!ctx_) throw std::runtime_error("ModbusServer: cannot create the libmodbus context");
  modbus_set_error_recovery(ctx_, MODBUS_ERROR_RECOVERY_NONE);
  modbus_set_indication_timeout(ctx_, 0, kIndicationTimeoutUs);
  modbus_set_byte_timeout(ctx_, 0, kServerByteTimeoutUs);
  stop_ = false;
  running_ = true;
  thread_ = std::thread([this] { run(); });
}

void ModbusServer::stop() {
  if (!running_) return;
  stop_ = true;
  const char b = 1;
  [[maybe_unused]] const ssize_t w = ::write(wake_[1], &b, 1);
  if (thread_.joinable()) thread_.join();
  running_ = false;
  for (int fd : clients_) ::close(fd);
  clients_.clear();
  close_listener();
  if (ctx_) {
    modbus_set_socket(ctx_, -1);  // the fds are ours; modbus_close must not touch them
    modbus_free(ctx_);
    ctx_ = nullptr;
  }
  for (int* fd : {&pty_master_, &pty_slave_hold_, &wake_[0], &wake_[1]}) {
    if (*fd >= 0) ::close(*fd);
    *fd = -1;
  }
}

void ModbusServer::inject(ModbusFault fault, int count, int exception_code) {
  std::lock_guard lock(fault_mutex_);
  fault_ = fault;
  fault_count_ = count;
  exception_code_ = exception_code;
}

void ModbusServer::drop_link(double hold_s) {
  std::lock_guard lock(fault_mutex_);
  silent_until_ns_ = now_ns() + static_cast<TimeNs>(hold_s * 1e9);
  drop_pending_ = true;
}

void ModbusServer::silence_for(double duration_s, int unit_id) {
  std::lock_guard lock(fault_mutex_);
  const TimeNs until = now_ns() + static_cast<TimeNs>(duration_s * 1e9);
  if (unit_id == 0) {
    silent_until_ns_ = until;
    return;
  }
  for (auto& [unit, t] : unit_silent_until_ns_) {
    if (unit == unit_id) {
      t = until;
      return;
    }
  }
  unit_silent_until_ns_.emplace_back(unit_id, until);
}

void ModbusServer::clear_fault() {
  std::lock_guard lock(fault_mutex_);
  fault_ = ModbusFault::kNone;
  fault_count_ = 0;
  silent_until_ns_ = 0;
  unit_silent_until_ns_.clear();
  drop_pending_ = false;
}

ServerCounters ModbusServer::counters() const {
  std::lock_guard lock(fault_mutex_);
  return counters_;
}

void ModbusServer::run() {
  (void)drivers::set_realtime_priority(options_.realtime_priority);
  const bool tcp = options_.transport == dm::Transport::kTcp;
  const auto step_us = static_cast<long>(options_.step_s * 1e6);
  TimeNs last_ns = now_ns();
  std::uint8_t query[MODBUS_TCP_MAX_ADU_LENGTH];
  while (!stop_) {
    fd_set rset;
    FD_ZERO(&rset);
    int max_fd = wake_[0];
    FD_SET(wake_[0], &rset);
    auto add = [&](int fd) {
      FD_SET(fd, &rset);
      max_fd = std::max(max_fd, fd);
    };
    if (tcp) {
      if (listen_fd_ >= 0) add(listen_fd_);
      for (int fd : clients_) add(fd);
    } else {
      add(pty_master_);
    }
    timeval tv{0, step_us};
    const int n = ::select(max_fd + 1, &rset, nullptr, nullptr, &tv);
    if (stop_) break;
    const TimeNs t = now_ns();
    const double dt = static_cast<double>(t - last_ns) * 1e-9;
    last_ns = t;
    for (auto& s : slots_) {
      std::lock_guard lock(*s.mutex);
      s.drive->advance(dt);
    }
    // Dropped link (TCP): close everything, refuse connections until the hold time has passed.
    bool silent = false;
    {
      std::lock_guard lock(fault_mutex_);
      silent = t < silent_until_ns_;
      if (tcp && drop_pending_) {
        drop_pending_ = false;
        for (int fd : clients_) ::close(fd);
        clients_.clear();
        close_listener();
        ++counters_.faults_applied;
        continue;
      }
    }
    if (tcp && listen_fd_ < 0 && !silent) {
      try {
        open_listener();
      } catch (const std::exception&) {
        // Port briefly unavailable; try again next step.
      }
      continue;
    }
    if (n <= 0) continue;
    if (FD_ISSET(wake_[0], &rset)) {
      char buf[16];
      while (::read(wake_[0], buf, sizeof(buf)) > 0) {
      }
    }
    if (tcp && listen_fd_ >= 0 && FD_ISSET(listen_fd_, &rset)) {
      const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
      if (fd >= 0) {
        clients_.push_back(fd);
        std::lock_guard lock(fault_mutex_);
        ++counters_.connections;
      }
    }
    std::vector<int> readable;
    if (tcp) {
      for (int fd : clients_) {
        if (FD_ISSET(fd, &rset)) readable.push_back(fd);
      }
    } else if (FD_ISSET(pty_master_, &rset)) {
      readable.push_back(pty_master_);
    }
    for (int fd : readable) {
      modbus_set_socket(ctx_, fd);
      const int rc = modbus_receive(ctx_, query);
      if (rc < 0) {
        if (tcp && errno != EMBBADDATA && errno != ETIMEDOUT) {
          ::close(fd);
          clients_.erase(std::remove(clients_.begin(), clients_.end(), fd), clients_.end());
        } else if (!tcp) {
          modbus_flush(ctx_);
        }
        continue;
      }
      if (rc == 0) continue;  // RTU request for another unit
      if (silent) continue;   // pulled cable: the request is lost
      serve_request(fd, query, rc);
    }
  }
}

void ModbusServer::serve_request(int fd, const std::uint8_t* query, int length) {
  const int hl = modbus_get_header_length(ctx_);
  if (length < hl + 1) return;
  const int unit = query[hl - 1];
  const int fc = query[hl];
  const bool has_range = length >= hl + 5;
  const auto address = has_range ? static_cast<std::uint16_t>((query[hl + 1] << 8) | query[hl + 2])
                                 : std::uint16_t{0};
  int count = has_range ? (query[hl + 3] << 8) | query[hl + 4] : 0;
  if (fc == MODBUS_FC_WRITE_SINGLE_REGISTER) count = 1;

  ModbusFault fault = ModbusFault::kNone;
  int exception_code = 0;
  {
    std::lock_guard lock(fault_mutex_);
    ++counters_.requests;
    const TimeNs t = now_ns();
    for (const auto& [u, until] : unit_silent_until_ns_) {
      if (u == unit && t < until) return;  // this drive does not answer
    }
    if (fault_ != ModbusFault::kNone && fault_count_ != 0) {
      fault = fault_;
      exception_code = exception_code_;
      if (fault_count_ > 0 && --fault_count_ == 0) fault_ = ModbusFault::kNone;
      ++counters_.faults_applied;
    }
  }
  switch (fault) {
    case ModbusFault::kNone:
      break;
    case ModbusFault::kNoReply:
      return;
    case ModbusFault::kException:
      modbus_reply_exception(ctx_, query, static_cast<unsigned>(exception_code));
      return;
    case ModbusFault::kGarbage:
      send_corrupt_reply(fd, query, length);
      return;
    case ModbusFault::kNoise:
      send_noise(fd);
      return;
    case ModbusFault::kDropLink:
      drop_link(0.2);
      return;
  }

  Slot* slot = nullptr;
  for (auto& s : slots_) {
    if (s.drive->unit_id() == unit) slot = &s;
  }
  auto reply_exception = [&](int code) {
    modbus_reply_exception(ctx_, query, static_cast<unsigned>(code));
    std::lock_guard lock(fault_mutex_);
    ++counters_.exceptions;
  };
  if (!slot) {
    reply_exception(kGatewayTarget);
    return;
  }
  std::lock_guard lock(*slot->mutex);
  ModbusDriveSim& drive = *slot->drive;
  int code = 0;
  bool write = false;
  switch (fc) {
    case MODBUS_FC_READ_HOLDING_REGISTERS:
      code = drive.check_read(false, address, count);
      break;
    case MODBUS_FC_READ_INPUT_REGISTERS:
      code = drive.check_read(true, address, count);
      break;
    case MODBUS_FC_WRITE_SINGLE_REGISTER:
    case MODBUS_FC_WRITE_MULTIPLE_REGISTERS:
      code = drive.check_write(address, count);
      write = true;
      break;
    default:
      code = kIllegalFunction;
      break;
  }
  if (count < 1) code = MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE;
  if (code != 0) {
    reply_exception(code);
    return;
  }
  drive.refresh_registers();
  if (modbus_reply(ctx_, query, length, drive.mapping()) >= 0) {
    std::lock_guard flock(fault_mutex_);
    ++counters_.replies;
  }
  if (write) drive.on_written(address, count);
}

void ModbusServer::send_corrupt_reply(int fd, const std::uint8_t* query, int length) {
  const bool tcp = options_.transport == dm::Transport::kTcp;
  const int hl = modbus_get_header_length(ctx_);
  if (length < hl + 5) return;
  const std::uint8_t fc = query[hl];
  std::vector<std::uint8_t> pdu = {fc};
  if (fc == MODBUS_FC_READ_HOLDING_REGISTERS || fc == MODBUS_FC_READ_INPUT_REGISTERS) {
    const int count = std::min((query[hl + 3] << 8) | query[hl + 4], MODBUS_MAX_READ_REGISTERS);
    pdu.push_back(static_cast<std::uint8_t>(2 * count));
    pdu.resize(pdu.size() + static_cast<size_t>(2 * count), 0);
  } else {
    pdu.insert(pdu.end(), query + hl + 1, query + hl + 5);  // echo address and value/count
  }
  std::vector<std::uint8_t> adu;
  if (tcp) {
    // A well-framed reply to a transaction the master never sent.
    const auto tid =
        static_cast<std::uint16_t>(((query[0] << 8) | query[1]) ^ kTransactionIdCorruption);
    const auto len = static_cast<std::uint16_t>(pdu.size() + 1);
    adu = {static_cast<std::uint8_t>(tid >> 8), static_cast<std::uint8_t>(tid & 0xFF), 0,       0,
           static_cast<std::uint8_t>(len >> 8), static_cast<std::uint8_t>(len & 0xFF), query[6]};
    adu.insert(adu.end(), pdu.begin(), pdu.end());
  } else {
    adu.push_back(query[0]);
    adu.insert(adu.end(), pdu.begin(), pdu.end());
    const std::uint16_t crc = crc16_modbus(adu.data(), adu.size());
    adu.push_back(static_cast<std::uint8_t>((crc & 0xFF) ^ 0xFF));  // corrupt CRC
    adu.push_back(static_cast<std::uint8_t>(crc >> 8));
  }
  write_all(fd, adu.data(), adu.size());
}

void ModbusServer::send_noise(int fd) {
  std::uniform_int_distribution<int> len(1, kMaxNoiseBytes);
  std::uniform_int_distribution<int> byte(0, 255);
  std::vector<std::uint8_t> noise(static_cast<size_t>(len(rng_)));
  for (auto& b : noise) b = static_cast<std::uint8_t>(byte(rng_));
  write_all(fd, noise.data(), noise.size());
}

}  // namespace ptz::sim::modbus
