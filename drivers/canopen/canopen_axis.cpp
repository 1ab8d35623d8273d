#include "drivers/canopen/canopen_axis.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <thread>

#include "drivers/canopen/udp_transport.hpp"

namespace ptz::drivers::canopen {
namespace {

constexpr int kMinEncoderBits = 8;
constexpr int kMaxEncoderBits = 31;
constexpr double kNsPerS = 1e9;
constexpr double kMsPerS = 1000.0;
constexpr std::uint32_t kDeviceProfileMask = 0xFFFF;
constexpr std::uint32_t kDeviceProfileCia402 = 402;
constexpr std::uint8_t kBits8 = 8, kBits16 = 16, kBits32 = 32;
constexpr std::uint8_t kRpdo1Bytes = 7;  // controlword + target + mode
constexpr std::uint8_t kTpdo1Bytes = 7;  // statusword + position + mode display
constexpr std::uint8_t kTpdo2Bytes = 8;  // velocity + following error
constexpr std::size_t kU8 = 1, kU16 = 2, kU32 = 4;
constexpr int kPollSleepUs = 500;
constexpr std::uint8_t kMaxPeriodValue = 255;
constexpr std::int8_t kPeriodIndexMs = -3;
constexpr std::int8_t kPeriodIndex100Us = -4;
constexpr double kDefaultQuickStopFactor = 2.0;

bool finite_positive(double v) { return std::isfinite(v) && v > 0.0; }

void require(bool ok, const std::string& field, const char* reason) {
  if (!ok) throw std::invalid_argument("CanopenAxisOptions." + field + ": " + reason);
}

}  // namespace

void CanopenAxisOptions::check() const {
  require(!name.empty(), "name", "must not be empty");
  require(node_id >= kMinNodeId && node_id <= kMaxNodeId, "node_id", "must be in [1, 127]");
  require(encoder_bits >= kMinEncoderBits && encoder_bits <= kMaxEncoderBits, "encoder_bits",
          "must be in [8, 31]");
  require(std::isfinite(limits.min_rad) && std::isfinite(limits.max_rad) &&
              limits.min_rad < limits.max_rad,
          "limits.min_rad", "must be finite and < limits.max_rad");
  require(std::isfinite(counts_per_unit) && counts_per_unit >= 0.0, "counts_per_unit", "must be >= 0");
  const double per_unit = counts_per_unit > 0.0 ? counts_per_unit
                                                : std::ldexp(1.0, encoder_bits) / (2.0 * std::numbers::pi);
  const double counts_max = per_unit *
      std::max(std::abs(limits.min_rad), std::abs(limits.max_rad));
  require(counts_max < std::numeric_limits<std::int32_t>::max(), "limits",
          "do not fit in 32-bit drive counts at this encoder resolution");
  require(finite_positive(limits.max_velocity_rad_s), "limits.max_velocity_rad_s", "must be > 0");
  require(finite_positive(limits.max_acceleration_rad_s2), "limits.max_acceleration_rad_s2",
          "must be > 0");
  require(finite_positive(following_error_window_rad), "following_error_window_rad", "must be > 0");
  require(finite_positive(following_error_timeout_s) && following_error_timeout_s < 60.0,
          "following_error_timeout_s", "must be in (0, 60)");
  require(std::isfinite(quick_stop_deceleration_rad_s2) && quick_stop_deceleration_rad_s2 >= 0.0,
          "quick_stop_deceleration_rad_s2", "must be >= 0");
  require(homing_method == kHomingOnHomeSwitchPositive || homing_method == kHomingOnCurrentPosition,
          "homing_method", "must be 19 (home switch) or 37 (current position)");
  require(finite_positive(homing_speed_rad_s), "homing_speed_rad_s", "must be > 0");
  require(std::isfinite(home_offset_rad), "home_offset_rad", "must be finite");
  require(finite_positive(sdo_timeout_s), "sdo_timeout_s", "must be > 0");
  require(finite_positive(boot_timeout_s), "boot_timeout_s", "must be > 0");
  require(drive_heartbeat_period_s >= 0.001 && drive_heartbeat_period_s <= 60.0,
          "drive_heartbeat_period_s", "must be in [0.001, 60]");
  require(drive_heartbeat_timeout_s > drive_heartbeat_period_s, "drive_heartbeat_timeout_s",
          "must be longer than drive_heartbeat_period_s");
  require(master_heartbeat_timeout_s >= 0.001 && master_heartbeat_timeout_s <= 60.0,
          "master_heartbeat_timeout_s", "must be in [0.001, 60]");
}

CanopenAxis::CanopenAxis(CanopenBus& bus, const CanopenAxisOptions& options)
    : bus_(bus), options_(options) {
  options_.check();
  if (!(options_.master_heartbeat_timeout_s > bus_.options().heartbeat_period_s)) {
    throw std::invalid_argument("CanopenAxisOptions.master_heartbeat_timeout_s: must be longer "
                                "than the bus heartbeat_period_s");
  }
  counts_per_rad_ = options_.counts_per_unit > 0.0
                       ? options_.counts_per_unit
                       : std::ldexp(1.0, options_.encoder_bits) / (2.0 * std::numbers::pi);
  sdo_timeout_ns_ = static_cast<TimeNs>(options_.sdo_timeout_s * kNsPerS);
  bus_.attach(this);
}

CanopenAxis::~CanopenAxis() { bus_.detach(this); }

std::int32_t CanopenAxis::to_counts(double rad) const {
  const double c = std::round(rad * counts_per_rad_);
  return static_cast<std::int32_t>(std::clamp(c, double{std::numeric_limits<std::int32_t>::min()},
                                              double{std::numeric_limits<std::int32_t>::max()}));
}

void CanopenAxis::fail(const std::string& what) const {
  throw std::runtime_error("canopen axis '" + options_.name + "' node " +
                           std::to_string(options_.node_id) + ": " + what);
}

SdoResult CanopenAxis::sdo_upload(ObjectAddress at) {
  return bus_.sdo_upload(options_.node_id, at, sdo_timeout_ns_);
}

SdoResult CanopenAxis::sdo_download(ObjectAddress at, std::uint32_t value, std::size_t size) {
  const auto bytes = sdo_bytes(value, size);
  return bus_.sdo_download(options_.node_id, at, bytes, sdo_timeout_ns_);
}

void CanopenAxis::write_u(ObjectAddress at, std::uint32_t value, std::size_t size) {
  const SdoResult r = sdo_download(at, value, size);
  if (!r.ok()) fail(r.describe("download", at, options_.node_id));
}

std::uint32_t CanopenAxis::read_u(ObjectAddress at) {
  const SdoResult r = sdo_upload(at);
  if (!r.ok()) fail(r.describe("upload", at, options_.node_id));
  return sdo_value(r.data);
}

bool CanopenAxis::wait_for(const std::function<bool()>& done, double timeout_s) const {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::nanoseconds(static_cast<std::int64_t>(timeout_s * kNsPerS));
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::microseconds(kPollSleepUs));
  }
  return true;
}

void CanopenAxis::map_pdo(std::uint16_t comm_index, std::uint16_t map_index, std::uint32_t cob_id,
                          std::initializer_list<std::uint32_t> entries) {
  // CiA 301 7.5.2.36: disable the PDO, clear the mapping, write entries, set the count, enable.
  write_u({comm_index, od::kPdoCobIdSub}, cob_id | cob::kPdoInvalid, kU32);
  write_u({map_index, 0}, 0, kU8);
  std::uint8_t sub = 1;
  for (std::uint32_t e : entries) write_u({map_index, sub++}, e, kU32);
  write_u({map_index, 0}, static_cast<std::uint32_t>(entries.size()), kU8);
  write_u({comm_index, od::kPdoTransmissionTypeSub}, kPdoSynchronousEverySync, kU8);
  write_u({comm_index, od::kPdoCobIdSub}, cob_id, kU32);
  // Read-back.
  if (read_u({map_index, 0}) != entries.size()) fail("PDO mapping read-back mismatch");
}

void CanopenAxis::configure() {
  configured_.store(false);
  pdo_active_.store(false);
  const std::uint8_t n = options_.node_id;
  // NMT: reset communication and wait for the boot-up message.
  boot_seen_.store(false);
  bus_.nmt(NmtCommand::kResetCommunication, n);
  if (!wait_for([this] { return boot_seen_.load(); }, options_.boot_timeout_s)) {
    fail("no boot-up message within " + std::to_string(options_.boot_timeout_s) +
         " s after NMT reset communication");
  }
  const std::uint32_t device_type = read_u(od::kDeviceType);
  if ((device_type & kDeviceProfileMask) != kDeviceProfileCia402) {
    fail("device type 0x" + std::to_string(device_type) + " is not a CiA 402 drive");
  }
  {
    const SdoResult r = sdo_upload(od::kDeviceName);  // segmented upload on most drives
    if (r.ok()) device_name_.assign(r.data.begin(), r.data.end());
  }
  // Heartbeats: ours consumed by the drive, the drive's consumed by us.
  write_u(od::kProducerHeartbeat,
          static_cast<std::uint32_t>(std::lround(options_.drive_heartbeat_period_s * kMsPerS)), kU16);
  write_u({od::kConsumerHeartbeat, 1},
          (static_cast<std::uint32_t>(bus_.options().master_node_id) << od::kHeartbeatNodeShift) |
              static_cast<std::uint32_t>(std::lround(options_.master_heartbeat_timeout_s * kMsPerS)),
          kU32);
  // PDO mapping.
  map_pdo(od::kRpdoCommunicationBase, od::kRpdoMappingBase, cob::kRpdo1Base + n,
          {od::mapping_entry(od::kControlword, kBits16), od::mapping_entry(od::kTargetPosition, kBits32),
           od::mapping_entry(od::kModesOfOperation, kBits8)});
  write_u({static_cast<std::uint16_t>(od::kRpdoCommunicationBase + 1), od::kPdoCobIdSub},
          (cob::kRpdo2Base + n) | cob::kPdoInvalid, kU32);
  map_pdo(od::kTpdoCommunicationBase, od::kTpdoMappingBase, cob::kTpdo1Base + n,
          {od::mapping_entry(od::kStatusword, kBits16), od::mapping_entry(od::kPositionActual, kBits32),
           od::mapping_entry(od::kModesOfOperationDisplay, kBits8)});
  map_pdo(static_cast<std::uint16_t>(od::kTpdoCommunicationBase + 1),
          static_cast<std::uint16_t>(od::kTpdoMappingBase + 1), cob::kTpdo2Base + n,
          {od::mapping_entry(od::kVelocityActual, kBits32),
           od::mapping_entry(od::kFollowingErrorActual, kBits32)});
  // Motion parameters (drive units).
  const auto& l = options_.limits;
  const auto u32 = [](std::int32_t v) { return static_cast<std::uint32_t>(v); };
  write_u(od::kSoftwareLimitMin, u32(to_counts(l.min_rad)), kU32);
  write_u(od::kSoftwareLimitMax, u32(to_counts(l.max_rad)), kU32);
  write_u(od::kFollowingErrorWindow, u32(to_counts(options_.following_error_window_rad)), kU32);
  write_u(od::kFollowingErrorTimeout,
          static_cast<std::uint32_t>(std::lround(options_.following_error_timeout_s * kMsPerS)), kU16);
  write_u(od::kMaxProfileVelocity, u32(to_counts(l.max_velocity_rad_s)), kU32);
  write_u(od::kProfileVelocity, u32(to_counts(l.max_velocity_rad_s)), kU32);
  write_u(od::kProfileAcceleration, u32(to_counts(l.max_acceleration_rad_s2)), kU32);
  write_u(od::kProfileDeceleration, u32(to_counts(l.max_acceleration_rad_s2)), kU32);
  const double qs = options_.quick_stop_deceleration_rad_s2 > 0.0
                        ? options_.quick_stop_deceleration_rad_s2
                        : kDefaultQuickStopFactor * l.max_acceleration_rad_s2;
  write_u(od::kQuickStopDeceleration, u32(to_counts(qs)), kU32);
  write_u(od::kQuickStopOptionCode, static_cast<std::uint32_t>(kQuickStopRampAndStay), kU16);
  write_u(od::kHomingMethod, static_cast<std::uint8_t>(options_.homing_method), kU8);
  write_u(od::kHomingSpeedSwitch, u32(to_counts(options_.homing_speed_rad_s)), kU32);
  write_u(od::kHomingSpeedZero, u32(to_counts(options_.homing_speed_rad_s)), kU32);
  write_u(od::kHomingAcceleration, u32(to_counts(l.max_acceleration_rad_s2)), kU32);
  write_u(od::kHomeOffset, u32(to_counts(options_.home_offset_rad)), kU32);
  // Interpolation period = SYNC period, as value * 10^index s.
  const double period_s = 1.0 / bus_.options().sync_hz;
  const double ms = period_s * kMsPerS;
  if (std::abs(ms - std::round(ms)) < 1e-9 && ms <= kMaxPeriodValue) {
    write_u(od::kInterpolationPeriodValue, static_cast<std::uint32_t>(std::lround(ms)), kU8);
    write_u(od::kInterpolationPeriodIndex, static_cast<std::uint8_t>(kPeriodIndexMs), kU8);
  } else if (period_s * 1e4 <= kMaxPeriodValue) {
    write_u(od::kInterpolationPeriodValue, static_cast<std::uint32_t>(std::lround(period_s * 1e4)), kU8);
    write_u(od::kInterpolationPeriodIndex, static_cast<std::uint8_t>(kPeriodIndex100Us), kU8);
  }
  write_u(od::kModesOfOperation, static_cast<std::uint8_t>(OperationMode::kProfilePosition), kU8);
  // Read back what the set-point checks rely on.
  if (static_cast<std::int32_t>(read_u(od::kSoftwareLimitMax)) != to_counts(l.max_rad)) {
    fail("software position limit read-back mismatch (0x607D:02)");
  }
  // Start with the target at the current position, then go operational.
  const auto actual = static_cast<std::int32_t>(read_u(od::kPositionActual));
  position_counts_.store(actual);
  target_counts_.store(actual);
  mode_request_.store(static_cast<std::int8_t>(OperationMode::kProfilePosition));
  goal_.store(static_cast<std::uint8_t>(Cia402Goal::kSwitchOnDisabled));
  homed_.store(false);
  homing_active_.store(false);
  const std::uint64_t samples_before = samples_.load();
  last_heartbeat_ns_.store(steady_now_ns());
  pdo_active_.store(true);
  bus_.nmt(NmtCommand::kStart, n);
  if (!wait_for([&] { return samples_.load() > samples_before + 1; }, options_.boot_timeout_s)) {
    pdo_active_.store(false);
    fail("no TPDO after NMT start (is SYNC running?)");
  }
  if (!wait_for([&] { return drive_nmt_state() == NmtState::kOperational; },
                options_.boot_timeout_s)) {
    pdo_active_.store(false);
    fail("drive heartbeat does not report NMT operational after NMT start");
  }
  configured_.store(true);
}

void CanopenAxis::activate() {
  if (!configured_.load()) fail("activate() before configure()");
  target_counts_.store(position_counts_.load());
  goal_.store(static_cast<std::uint8_t>(Cia402Goal::kOperationEnabled));
  // Judged on a statusword sent after this call: drive_state() is the controller's view as of the
  // last SYNC, which right after a fault (a recovery) can still say Operation enabled.
  const std::uint64_t samples_before = samples_.load();
  if (!wait_for(
          [&] {
            return samples_.load() > samples_before + 1 &&
                   decode_statusword(statusword_.load()) == Cia402State::kOperationEnabled;
          },
          options_.boot_timeout_s)) {
    fail(std::string("drive did not reach Operation enabled (state: ") + to_string(drive_state()) +
         ")");
  }
}

void CanopenAxis::deactivate() {
  goal_.store(static_cast<std::uint8_t>(Cia402Goal::kSwitchOnDisabled));
  if (!configured_.load()) return;
  wait_for(
      [this] {
        const auto s = drive_state();
        return s == Cia402State::kSwitchOnDisabled || s == Cia402State::kFault;
      },
      options_.boot_timeout_s);
}

TimeNs CanopenAxis::setpoint_time_ns() const {
  return bus_.next_sync_ns() + bus_.sync_period_ns();
}

CycleResult CanopenAxis::read(AxisState* state) {
  std::uint16_t sw_now;
  {
    std::lock_guard lock(sample_mutex_);
    sw_now = statusword_.load();
    state->position_rad = to_rad(position_counts_.load());
    state->measured_at_ns = measured_at_ns_.load();
  }
  state->velocity_rad_s = to_rad(velocity_counts_.load());
  const Cia402State s = decode_statusword(sw_now);
  switch (s) {
    case Cia402State::kOperationEnabled:
      state->drive_state = homing_active_.load() ? DriveState::kHoming : DriveState::kEnabled;
      break;
    case Cia402State::kQuickStopActive: state->drive_state = DriveState::kQuickStop; break;
    case Cia402State::kFaultReactionActive:
    case Cia402State::kFault: state->drive_state = DriveState::kFault; break;
    case Cia402State::kUnknown: state->drive_state = DriveState::kUnknown; break;
    default: state->drive_state = DriveState::kDisabled; break;
  }
  const std::uint16_t code = emcy_code_.load();
  state->error_code = code;
  if (code != emcy::kNoError) {
    state->error_text = emcy_text(code);
  } else {
    state->error_text.clear();
  }
  state->communication_fault =
      state->drive_state == DriveState::kFault && emcy::is_can_communication(code);
  if (!configured_.load()) return CycleResult::fail("not configured");
  const TimeNs silent = steady_now_ns() - last_heartbeat_ns_.load();
  if (static_cast<double>(silent) > options_.drive_heartbeat_timeout_s * kNsPerS) {
    char buf[128];
    std::snprintf(buf, sizeof(buf), "canopen axis '%s' node %u: drive lost (no heartbeat for %.0f ms)",
                  options_.name.c_str(), options_.node_id, static_cast<double>(silent) / 1e6);
    return CycleResult::deactivate(buf);
  }
  if (drive_nmt_state() != NmtState::kOperational) {
    return CycleResult::deactivate("canopen axis '" + options_.name + "': drive NMT state " +
                                   to_string(drive_nmt_state()) + " (rebooted?)");
  }
  if (state->drive_state == DriveState::kFault) {
    char buf[160];
    std::snprintf(buf, sizeof(buf), "canopen axis '%s' node %u: drive fault, EMCY 0x%04X (%s)",
                  options_.name.c_str(), options_.node_id, code, emcy_text(code));
    return CycleResult::fail(buf);
  }
  return CycleResult::ok();
}

CycleResult CanopenAxis::write_position(double position_rad) {
  if (!std::isfinite(position_rad)) return CycleResult::fail("set-point is not finite");
  const auto& l = options_.limits;
  if (position_rad < l.min_rad || position_rad > l.max_rad) {
    char buf[160];
    std::snprintf(buf, sizeof(buf), "axis '%s': set-point %.6f rad outside soft limits [%.6f, %.6f]",
                  options_.name.c_str(), position_rad, l.min_rad, l.max_rad);
    return CycleResult::fail(buf);
  }
  const auto mode = static_cast<OperationMode>(mode_request_.load());
  if (mode == OperationMode::kHoming) return CycleResult::fail("set-point refused while homing");
  target_counts_.store(to_counts(position_rad));
  if (mode == OperationMode::kProfilePosition) pp_new_setpoint_.store(true);
  return CycleResult::ok();
}

CycleResult CanopenAxis::set_mode(AxisMode mode) {
  switch (mode) {
    case AxisMode::kProfilePosition:
      target_counts_.store(position_counts_.load());
      homing_active_.store(false);
      mode_request_.store(static_cast<std::int8_t>(OperationMode::kProfilePosition));
      break;
    case AxisMode::kCyclicSynchronousPosition:
      target_counts_.store(position_counts_.load());
      homing_active_.store(false);
      mode_request_.store(static_cast<std::int8_t>(OperationMode::kCyclicSynchronousPosition));
      break;
    case AxisMode::kHoming:
      mode_request_.store(static_cast<std::int8_t>(OperationMode::kHoming));
      break;
  }
  return CycleResult::ok();
}

CycleResult CanopenAxis::home() {
  homed_.store(false);
  homing_active_.store(true);
  mode_request_.store(static_cast<std::int8_t>(OperationMode::kHoming));
  homing_request_.store(true);
  return CycleResult::ok();
}

CycleResult CanopenAxis::quick_stop() {
  goal_.store(static_cast<std::uint8_t>(Cia402Goal::kQuickStop));
  return CycleResult::ok();
}

CycleResult CanopenAxis::fault_reset() {
  goal_.store(static_cast<std::uint8_t>(Cia402Goal::kSwitchOnDisabled));
  fault_reset_request_.store(true);
  return CycleResult::ok();
}

void CanopenAxis::on_frame(const CanFrame& frame, TimeNs received_ns) {
  if (frame.is_remote() || frame.is_error() || frame.is_extended()) return;
  const CobId c = split_cob_id(frame.id());
  const auto d = frame.payload();
  if (c.function == cob::kTpdo1Base) {
    if (frame.len < kTpdo1Bytes) return;
    std::lock_guard lock(sample_mutex_);
    statusword_.store(get_u16(d, 0));
    position_counts_.store(static_cast<std::int32_t>(get_u32(d, 2)));
    mode_display_.store(static_cast<std::int8_t>(d[6]));
    measured_at_ns_.store(bus_.last_sync_ns());
    samples_.fetch_add(1);
  } else if (c.function == cob::kTpdo2Base) {
    if (frame.len < kTpdo2Bytes) return;
    velocity_counts_.store(static_cast<std::int32_t>(get_u32(d, 0)));
    following_error_counts_.store(static_cast<std::int32_t>(get_u32(d, 4)));
  } else if (c.function == cob::kEmcyBase) {
    if (const auto e = decode_emergency(frame)) {
      emcy_code_.store(e->error_code);
      emcy_count_.fetch_add(1);
    }
  } else if (c.function == cob::kHeartbeatBase) {
    if (const auto h = decode_heartbeat(frame)) {
      last_heartbeat_ns_.store(received_ns);
      nmt_state_.store(static_cast<std::uint8_t>(h->state));
      if (h->state == NmtState::kBootUp) {
        boot_seen_.store(true);
        pdo_active_.store(false);
      }
    }
  }
}

void CanopenAxis::before_sync(TimeNs sync_ns, CanTransport& transport) {
  (void)sync_ns;
  if (!pdo_active_.load()) return;
  controller_.set_goal(static_cast<Cia402Goal>(goal_.load()));
  if (fault_reset_request_.exchange(false)) controller_.request_fault_reset();
  const std::uint16_t s = statusword_.load();
  std::uint16_t control = controller_.update(s);
  const Cia402State state = controller_.state();
  cia_state_.store(static_cast<std::uint8_t>(state));
  const std::int8_t mode = mode_request_.load();
  const bool mode_active = state == Cia402State::kOperationEnabled && mode_display_.load() == mode;
  if (!mode_active) {
    pp_bit_high_ = false;
    homing_bit_high_ = false;
  } else if (mode == static_cast<std::int8_t>(OperationMode::kProfilePosition)) {
    // Handshake: raise new-set-point with the target, lower it once acknowledged.
    if (pp_bit_high_) {
      if (s & sw::kSetpointAcknowledge) pp_bit_high_ = false;
    } else if (!(s & sw::kSetpointAcknowledge) && pp_new_setpoint_.exchange(false)) {
      pp_bit_high_ = true;
    }
    if (pp_bit_high_) control |= cw::kNewSetpoint | cw::kChangeSetImmediately;
  } else if (mode == static_cast<std::int8_t>(OperationMode::kHoming)) {
    if (homing_bit_high_) {
      if (s & sw::kHomingError) {
        homing_bit_high_ = false;
        homing_active_.store(false);
      } else if ((s & sw::kHomingAttained) && (s & sw::kTargetReached) &&
                 samples_.load() > homing_edge_sample_) {
        homing_bit_high_ = false;
        homing_active_.store(false);
        homed_.store(true);
      }
    } else if (homing_request_.exchange(false)) {
      homing_bit_high_ = true;
      homing_edge_sample_ = samples_.load();
    }
    if (homing_bit_high_) control |= cw::kHomingStart;
  }
  CanFrame f;
  f.can_id = cob::kRpdo1Base + options_.node_id;
  f.len = kRpdo1Bytes;
  put_u16(f.data, 0, control);
  put_u32(f.data, 2, static_cast<std::uint32_t>(target_counts_.load()));
  f.data[6] = static_cast<std::uint8_t>(mode);
  transport.send(f);
}

}  // namespace ptz::drivers::canopen
