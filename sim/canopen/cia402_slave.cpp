#include "sim/canopen/cia402_slave.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "drivers/canopen/canopen_bus.hpp"
#include "drivers/canopen/nmt.hpp"
#include "drivers/canopen/udp_transport.hpp"

namespace ptz::sim::canopen {

namespace dc = drivers::canopen;
namespace od = dc::od;
namespace cob = dc::cob;
namespace sw = dc::sw;
namespace cw = dc::cw;
namespace emcy = dc::emcy;
using dc::CanFrame;
using dc::OperationMode;

namespace {

constexpr int kPdoCount = 2;  // RPDO1/2, TPDO1/2
constexpr std::uint16_t kCommunicationFirst = 0x1000;  // communication profile area (CiA 301)
constexpr std::uint16_t kCommunicationLast = 0x1FFF;
constexpr std::uint32_t kDeviceTypeServo = 0x00020192;  // CiA 402, servo drive
constexpr std::uint32_t kProductCode = 0x0402;
constexpr std::uint32_t kSupportedModes = (1u << 0) | (1u << 5) | (1u << 7);  // pp, hm, csp
constexpr std::size_t kScratchBytes = 256;
constexpr std::uint8_t kMaxSynchronousType = 240;
constexpr TimeNs kNsPerMs = 1'000'000;
constexpr double kNsPerS = 1e9;
constexpr double kDefaultSyncPeriodS = 0.01;
constexpr std::int64_t kI32Min = std::numeric_limits<std::int32_t>::min();
constexpr std::int64_t kI32Max = std::numeric_limits<std::int32_t>::max();
constexpr std::int64_t kU32Max = std::numeric_limits<std::uint32_t>::max();
constexpr std::int64_t kU16Max = std::numeric_limits<std::uint16_t>::max();
constexpr std::int64_t kU8Max = std::numeric_limits<std::uint8_t>::max();
constexpr std::int64_t kI8Min = std::numeric_limits<std::int8_t>::min();
constexpr std::int64_t kI8Max = std::numeric_limits<std::int8_t>::max();
constexpr std::int64_t kI16Min = std::numeric_limits<std::int16_t>::min();
constexpr std::int64_t kI16Max = std::numeric_limits<std::int16_t>::max();
constexpr int kBitsPerByte = 8;
constexpr int kMaxPdoBits = 64;
constexpr TimeNs kHostPollNs = 1'000'000;
constexpr int kMaxFramesPerAdvance = 256;  // a flood of frames still lets the slaves advance
constexpr double kMsPerS = 1000.0;

std::int64_t saturate_i32(double v) {
  return static_cast<std::int64_t>(std::clamp(std::llround(v), static_cast<long long>(kI32Min),
                                              static_cast<long long>(kI32Max)));
}

bool powered(Cia402State s) {
  return s == Cia402State::kOperationEnabled || s == Cia402State::kQuickStopActive ||
         s == Cia402State::kFaultReactionActive;
}

}  // namespace

void Cia402SlaveOptions::check() const {
  if (node_id < dc::kMinNodeId || node_id > dc::kMaxNodeId) {
    throw std::invalid_argument("Cia402SlaveOptions.node_id: must be in [1, 127]");
  }
  if (!std::isfinite(home_switch_rad)) {
    throw std::invalid_argument("Cia402SlaveOptions.home_switch_rad: must be finite");
  }
  dynamics.check();
}

Cia402Slave::Cia402Slave(const Cia402SlaveOptions& options, TimeNs now, DriveDynamics* external)
    : options_(options), sdo_(options.node_id) {
  if (external) {
    options_.dynamics = external->options();  // the object dictionary describes the shared model
    dyn_ = external;
  }
  options_.check();
  if (!external) {
    owned_ = std::make_unique<DriveDynamics>(options_.dynamics);
    dyn_ = owned_.get();
  }
  last_step_ = now;
  build_object_dictionary();
  nmt_ = NmtState::kBootUp;  // the boot-up message goes out on the first advance()
  state_ = Cia402State::kNotReadyToSwitchOn;
}

void Cia402Slave::build_object_dictionary() {
  od_ = ObjectDictionary{};
  const auto rw = Access::kReadWrite;
  const auto ro = Access::kReadOnly;
  const std::uint8_t n = options_.node_id;
  od_.add_int(od::kDeviceType, 4, false, kDeviceTypeServo, ro, false, 0, kU32Max);
  od_.add_int(od::kErrorRegister, 1, false, 0, ro, true, 0, kU8Max);
  od_.add_int(od::kSyncCobId, 4, false, cob::kSync, rw, false, 0, kU32Max);
  od_.add_int(od::kCommunicationCyclePeriod, 4, false, 0, rw, false, 0, kU32Max);
  const std::string& name = options_.device_name;
  od_.add_bytes(od::kDeviceName,
                std::span<const std::uint8_t>(reinterpret_cast<const std::uint8_t*>(name.data()),
                                              name.size()),
                name.size(), ro);
  od_.add_int({od::kConsumerHeartbeat, 0}, 1, false, 1, ro, false, 0, kU8Max);
  od_.add_int({od::kConsumerHeartbeat, 1}, 4, false, 0, rw, false, 0, kU32Max);
  od_.add_int(od::kProducerHeartbeat, 2, false, 0, rw, false, 0, kU16Max);
  od_.add_int({od::kIdentityVendor.index, 0}, 1, false, 2, ro, false, 0, kU8Max);
  od_.add_int(od::kIdentityVendor, 4, false, options_.vendor_id, ro, false, 0, kU32Max);
  od_.add_int(od::kIdentityProduct, 4, false, kProductCode, ro, false, 0, kU32Max);
  const std::uint32_t rpdo_base[kPdoCount] = {cob::kRpdo1Base, cob::kRpdo2Base};
  const std::uint32_t tpdo_base[kPdoCount] = {cob::kTpdo1Base, cob::kTpdo2Base};
  for (int p = 0; p < kPdoCount; ++p) {
    for (const auto& [comm, map, base] :
         {std::tuple{od::kRpdoCommunicationBase, od::kRpdoMappingBase, rpdo_base[p]},
          std::tuple{od::kTpdoCommunicationBase, od::kTpdoMappingBase, tpdo_base[p]}}) {
      const auto ci = static_cast<std::uint16_t>(comm + p);
      const auto mi = static_cast<std::uint16_t>(map + p);
      od_.add_int({ci, 0}, 1, false, 2, ro, false, 0, kU8Max);
      od_.add_int({ci, od::kPdoCobIdSub}, 4, false, (base + n) | cob::kPdoInvalid, rw, false, 0,
                  kU32Max);
      od_.add_int({ci, od::kPdoTransmissionTypeSub}, 1, false, dc::kPdoEventDriven, rw, false, 0,
                  kU8Max);
      od_.add_int({mi, 0}, 1, false, 0, rw, false, 0, od::kPdoMaxMappedObjects);
      for (std::uint8_t s = 1; s <= od::kPdoMaxMappedObjects; ++s) {
        od_.add_int({mi, s}, 4, false, 0, rw, false, 0, kU32Max);
      }
    }
  }
  od_.add_bytes(od::kScratchDomain, {}, kScratchBytes, rw);

  const double cpr = dyn_->counts_per_rad();
  const auto& dyn = options_.dynamics;
  od_.add_int(od::kErrorCode, 2, false, 0, ro, true, 0, kU16Max);
  od_.add_int(od::kControlword, 2, false, 0, rw, true, 0, kU16Max);
  od_.add_int(od::kStatusword, 2, false, 0, ro, true, 0, kU16Max);
  od_.add_int(od::kQuickStopOptionCode, 2, true, dc::kQuickStopRampAndStay, rw, false, kI16Min,
              kI16Max);
  od_.add_int(od::kModesOfOperation, 1, true, 0, rw, true, kI8Min, kI8Max);
  od_.add_int(od::kModesOfOperationDisplay, 1, true, 0, ro, true, kI8Min, kI8Max);
  od_.add_int(od::kPositionDemand, 4, true, 0, ro, true, kI32Min, kI32Max);
  od_.add_int(od::kPositionActual, 4, true, 0, ro, true, kI32Min, kI32Max);
  od_.add_int(od::kFollowingErrorWindow, 4, false,
              std::llround(dyn.following_error_window_rad * cpr), rw, false, 0, kU32Max);
  od_.add_int(od::kFollowingErrorTimeout, 2, false,
              std::llround(dyn.following_error_time_s * kMsPerS), rw, false, 0, kU16Max);
  od_.add_int(od::kPositionWindow, 4, false, 1, rw, false, 0, kU32Max);
  od_.add_int(od::kVelocityActual, 4, true, 0, ro, true, kI32Min, kI32Max);
  od_.add_int(od::kTargetPosition, 4, true, 0, rw, true, kI32Min, kI32Max);
  od_.add_int(od::kHomeOffset, 4, true, 0, rw, false, kI32Min, kI32Max);
  od_.add_int({od::kSoftwareLimitMin.index, 0}, 1, false, 2, ro, false, 0, kU8Max);
  od_.add_int(od::kSoftwareLimitMin, 4, true, kI32Min, rw, false, kI32Min, kI32Max);
  od_.add_int(od::kSoftwareLimitMax, 4, true, kI32Max, rw, false, kI32Min, kI32Max);
  const std::int64_t vmax = saturate_i32(dyn.max_velocity_rad_s * cpr);
  const std::int64_t amax = saturate_i32(dyn.max_acceleration_rad_s2 * cpr);
  od_.add_int(od::kMaxProfileVelocity, 4, false, vmax, rw, false, 0, kU32Max);
  od_.add_int(od::kProfileVelocity, 4, false, vmax, rw, false, 0, kU32Max);
  od_.add_int(od::kProfileAcceleration, 4, false, amax, rw, false, 0, kU32Max);
  od_.add_int(od::kProfileDeceleration, 4, false, amax, rw, false, 0, kU32Max);
  od_.add_int(od::kQuickStopDeceleration, 4, false,
              saturate_i32(dyn.quick_stop_deceleration_rad_s2 * cpr), rw, false, 0, kU32Max);
  od_.add_int(od::kHomingMethod, 1, true, dc::kHomingOnCurrentPosition, rw, false, kI8Min, kI8Max);
  od_.add_int({od::kHomingSpeedSwitch.index, 0}, 1, false, 2, ro, false, 0, kU8Max);
  od_.add_int(od::kHomingSpeedSwitch, 4, false, vmax / 4, rw, false, 0, kU32Max);
  od_.add_int(od::kHomingSpeedZero, 4, false, vmax / 8, rw, false, 0, kU32Max);
  od_.add_int(od::kHomingAcceleration, 4, false, amax, rw, false, 0, kU32Max);
  od_.add_int({od::kInterpolationPeriodValue.index, 0}, 1, false, 2, ro, false, 0, kU8Max);
  od_.add_int(od::kInterpolationPeriodValue, 1, false, 0, rw, false, 0, kU8Max);
  od_.add_int(od::kInterpolationPeriodIndex, 1, true, -3, rw, false, kI8Min, kI8Max);
  od_.add_int(od::kFollowingErrorActual, 4, true, 0, ro, true, kI32Min, kI32Max);
  od_.add_int(od::kSupportedDriveModes, 4, false, kSupportedModes, ro, false, 0, kU32Max);
  od_.set_write_check([this](ObjectAddress at, ObjectDictionary::Entry& e) { return check_write(at, e); });
}

dc::SdoAbort Cia402Slave::check_write(ObjectAddress at, ObjectDictionary::Entry& entry) {
  using dc::SdoAbort;
  const auto value = [&] {
    std::int64_t v = 0;
    for (std::size_t i = 0; i < entry.value.size(); ++i) v |= std::int64_t{entry.value[i]} << (8 * i);
    return v;
  }();
  const bool is_mapping = (at.index >= od::kRpdoMappingBase && at.index < od::kRpdoMappingBase + kPdoCount) ||
                          (at.index >= od::kTpdoMappingBase && at.index < od::kTpdoMappingBase + kPdoCount);
  if (is_mapping) {
    const bool rx = at.index < od::kTpdoMappingBase;
    const int p = at.index - (rx ? od::kRpdoMappingBase : od::kTpdoMappingBase);
    const std::uint16_t comm = static_cast<std::uint16_t>(
        (rx ? od::kRpdoCommunicationBase : od::kTpdoCommunicationBase) + p);
    const auto cob_id = static_cast<std::uint32_t>(od_.get({comm, od::kPdoCobIdSub}));
    if (!(cob_id & cob::kPdoInvalid)) return SdoAbort::kDeviceState;  // disable the PDO first
    if (at.sub == 0) {
      int bits = 0;
      for (std::uint8_t s = 1; s <= value; ++s) {
        const auto m = static_cast<std::uint32_t>(od_.get({at.index, s}));
        const auto* obj = od_.find(od::mapping_object(m));
        if (obj == nullptr) return SdoAbort::kNoObject;
        if (!obj->mappable || obj->size * kBitsPerByte != od::mapping_bits(m)) {
          return SdoAbort::kNotMappable;
        }
        bits += od::mapping_bits(m);
      }
      if (bits > kMaxPdoBits) return SdoAbort::kPdoLength;
    } else {
      if (od_.get({at.index, 0}) != 0) return SdoAbort::kDeviceState;  // set sub 0 to 0 first
      const auto m = static_cast<std::uint32_t>(value);
      const auto* obj = od_.find(od::mapping_object(m));
      if (obj == nullptr) return SdoAbort::kNoObject;
      if (!obj->mappable || obj->size * kBitsPerByte != od::mapping_bits(m)) {
        return SdoAbort::kNotMappable;
      }
    }
    return SdoAbort::kNone;
  }
  if (at == od::kModesOfOperation) {
    const auto mode = static_cast<std::int8_t>(value);
    if (mode != static_cast<std::int8_t>(OperationMode::kProfilePosition) &&
        mode != static_cast<std::int8_t>(OperationMode::kHoming) &&
        mode != static_cast<std::int8_t>(OperationMode::kCyclicSynchronousPosition)) {
      return SdoAbort::kValueRange;
    }
  }
  if (at == od::kFollowingErrorWindow || at == od::kFollowingErrorTimeout) {
    const double window = static_cast<double>(value) / counts_per_rad();
    const double time = static_cast<double>(od_.get(od::kFollowingErrorTimeout)) / kMsPerS;
    if (at == od::kFollowingErrorWindow) {
      dyn_->set_following_error_window(window, time);
    } else {
      dyn_->set_following_error_window(
          static_cast<double>(od_.get(od::kFollowingErrorWindow)) / counts_per_rad(),
          static_cast<double>(value) / kMsPerS);
    }
  }
  if ((at == od::kSoftwareLimitMin || at == od::kSoftwareLimitMax) &&
      od_.get(od::kSoftwareLimitMin) > od_.get(od::kSoftwareLimitMax)) {
    return SdoAbort::kMaxBelowMin;
  }
  if (at == ObjectAddress{od::kConsumerHeartbeat, 1}) {
    master_heard_.reset();
    heartbeat_lost_ = false;
  }
  if (at == od::kProducerHeartbeat) next_heartbeat_ = last_step_;
  return SdoAbort::kNone;
}

void Cia402Slave::step_to(TimeNs now) {
  if (now > last_step_) {
    // An external model is stepped by its owner (RigSim::advance_to under the shared mutex).
    if (owned_) dyn_->step(static_cast<double>(now - last_step_) / kNsPerS);
    last_step_ = now;
  }
}

void Cia402Slave::boot(TimeNs now, std::vector<CanFrame>* out, bool reset_application) {
  if (reset_application) {
    build_object_dictionary();
  } else {
    // Reset communication: the communication profile area back to defaults, the rest kept.
    ObjectDictionary keep = std::move(od_);
    build_object_dictionary();
    keep.copy_range_from(od_, kCommunicationFirst, kCommunicationLast);
    od_ = std::move(keep);
  }
  dyn_->set_enabled(false);
  state_ = Cia402State::kSwitchOnDisabled;
  mode_display_ = 0;
  master_heard_.reset();
  heartbeat_lost_ = false;
  fault_stopping_ = false;
  homing_active_ = homing_attained_ = homing_error_ = false;
  pending_rpdo_.assign(kPdoCount, {});
  sync_counter_.assign(kPdoCount, 0);
  last_controlword_ = 0;
  out->push_back(dc::make_heartbeat(options_.node_id, NmtState::kBootUp));
  nmt_ = NmtState::kPreOperational;
  next_heartbeat_ = now;
  update_actuals();
}

std::int64_t Cia402Slave::clip_to_limits(std::int64_t counts) {
  const std::int64_t lo = od_.get(od::kSoftwareLimitMin);
  const std::int64_t hi = od_.get(od::kSoftwareLimitMax);
  const std::int64_t c = std::clamp(counts, lo, hi);
  internal_limit_ = c != counts;
  return c;
}

void Cia402Slave::on_frame(const CanFrame& frame, TimeNs now, std::vector<CanFrame>* out) {
  step_to(now);
  if (silent_ || nmt_ == NmtState::kBootUp || frame.is_extended() || frame.is_remote() ||
      frame.is_error()) {
    return;
  }
  const std::uint32_t id = frame.id();
  const std::uint8_t node = options_.node_id;
  if (id == cob::kNmt) {
    if (frame.len != 2 || (frame.data[1] != dc::kNmtAllNodes && frame.data[1] != node)) return;
    switch (static_cast<dc::NmtCommand>(frame.data[0])) {
      case dc::NmtCommand::kStart: nmt_ = NmtState::kOperational; break;
      case dc::NmtCommand::kStop: nmt_ = NmtState::kStopped; break;
      case dc::NmtCommand::kEnterPreOperational: nmt_ = NmtState::kPreOperational; break;
      case dc::NmtCommand::kResetNode: boot(now, out, true); break;
      case dc::NmtCommand::kResetCommunication: boot(now, out, false); break;
    }
    return;
  }
  if (id == static_cast<std::uint32_t>(od_.get(od::kSyncCobId) & dc::kCanSffMask)) {
    if (nmt_ == NmtState::kOperational) on_sync(now, out);
    return;
  }
  if (id == cob::kRsdoBase + node) {
    if (nmt_ == NmtState::kStopped) return;
    const std::uint16_t cw_before = static_cast<std::uint16_t>(od_.get(od::kControlword));
    CanFrame reply;
    if (sdo_.on_request(frame, od_, &reply)) out->push_back(reply);
    const bool wrote_controlword =
        dc::sdo::specifier(frame.data[0]) == dc::sdo::kCcsInitiateDownload &&
        dc::get_u16(frame.data, 1) == od::kControlword.index;
    if (od_.get(od::kControlword) != cw_before || wrote_controlword) {
      process_controlword(now, out);
    }
    return;
  }
  const auto consumer = static_cast<std::uint32_t>(od_.get({od::kConsumerHeartbeat, 1}));
  const std::uint32_t producer = (consumer >> od::kHeartbeatNodeShift) & cob::kNodeMask;
  if (producer != 0 && id == cob::kHeartbeatBase + producer) {
    master_heard_ = now;
    return;
  }
  if (nmt_ != NmtState::kOperational) return;
  for (int p = 0; p < kPdoCount; ++p) {
    const auto c = static_cast<std::uint32_t>(
        od_.get({static_cast<std::uint16_t>(od::kRpdoCommunicationBase + p), od::kPdoCobIdSub}));
    if (!(c & cob::kPdoInvalid) && id == (c & dc::kCanSffMask)) {
      on_rpdo(p, frame, now, out);
      return;
    }
  }
}

void Cia402Slave::on_rpdo(int p, const CanFrame& frame, TimeNs now, std::vector<CanFrame>* out) {
  ++events_.rpdos;
  const auto mi = static_cast<std::uint16_t>(od::kRpdoMappingBase + p);
  int bits = 0;
  for (std::uint8_t s = 1; s <= od_.get({mi, 0}); ++s) {
    bits += od::mapping_bits(static_cast<std::uint32_t>(od_.get({mi, s})));
  }
  if (frame.len * kBitsPerByte < bits) {
    od_.set(od::kErrorRegister, od_.get(od::kErrorRegister) | dc::error_register::kCommunication);
    out->push_back(dc::make_emergency(options_.node_id, emcy::kPdoLength,
                                      static_cast<std::uint8_t>(od_.get(od::kErrorRegister))));
    ++events_.emcy_sent;
    events_.last_emcy = emcy::kPdoLength;
    return;
  }
  const auto type = od_.get(
      {static_cast<std::uint16_t>(od::kRpdoCommunicationBase + p), od::kPdoTransmissionTypeSub});
  if (type <= kMaxSynchronousType) {
    pending_rpdo_[p].assign(frame.data.begin(), frame.data.begin() + frame.len);
  } else {
    apply_rpdo(p, frame.payload());
    process_controlword(now, out);
  }
}

void Cia402Slave::apply_rpdo(int p, std::span<const std::uint8_t> data) {
  const auto mi = static_cast<std::uint16_t>(od::kRpdoMappingBase + p);
  std::size_t byte = 0;
  for (std::uint8_t s = 1; s <= od_.get({mi, 0}); ++s) {
    const auto m = static_cast<std::uint32_t>(od_.get({mi, s}));
    const std::size_t n = od::mapping_bits(m) / kBitsPerByte;
    if (byte + n > data.size()) return;
    const ObjectAddress obj = od::mapping_object(m);
    auto* e = od_.find(obj);
    if (e != nullptr && e->size == n) {
      std::copy_n(data.begin() + static_cast<std::ptrdiff_t>(byte), n, e->value.begin());
    }
    byte += n;
  }
}

void Cia402Slave::on_sync(TimeNs now, std::vector<CanFrame>* out) {
  ++events_.syncs;
  double period = static_cast<double>(od_.get(od::kInterpolationPeriodValue)) *
                  std::pow(10.0, static_cast<double>(od_.get(od::kInterpolationPeriodIndex)));
  if (!(period > 0.0)) {
    period = last_sync_ >= 0 ? static_cast<double>(now - last_sync_) / kNsPerS : kDefaultSyncPeriodS;
  }
  last_sync_ = now;
  bool applied = false;
  for (int p = 0; p < kPdoCount; ++p) {
    if (!pending_rpdo_[p].empty()) {
      apply_rpdo(p, pending_rpdo_[p]);
      pending_rpdo_[p].clear();
      applied = true;
    }
  }
  if (applied) process_controlword(now, out);
  if (state_ == Cia402State::kOperationEnabled &&
      mode_display_ == static_cast<std::int8_t>(OperationMode::kCyclicSynchronousPosition)) {
    const std::int64_t target = clip_to_limits(od_.get(od::kTargetPosition));
    dyn_->set_cyclic_setpoint(rad(target), period);
  }
  update_actuals();
  send_tpdos(out);
}

void Cia402Slave::process_controlword(TimeNs now, std::vector<CanFrame>* out) {
  (void)now;
  const auto c = static_cast<std::uint16_t>(od_.get(od::kControlword));
  const bool reset_edge = (c & cw::kFaultReset) && !(last_controlword_ & cw::kFaultReset);
  const bool bit4_edge = (c & cw::kNewSetpoint) && !(last_controlword_ & cw::kNewSetpoint);
  const Cia402State before = state_;
  if (state_ == Cia402State::kFault) {
    if (reset_edge) {
      dyn_->clear_fault();
      heartbeat_lost_ = false;
      master_heard_.reset();
      fault_stopping_ = false;
      od_.set(od::kErrorCode, emcy::kNoError);
      od_.set(od::kErrorRegister, 0);
      out->push_back(dc::make_emergency(options_.node_id, emcy::kNoError, 0));
      ++events_.emcy_sent;
      state_ = Cia402State::kSwitchOnDisabled;
    }
  } else {
    state_ = dc::next_drive_state(state_, c, reset_edge);
  }
  if (state_ != before) {
    if (state_ == Cia402State::kOperationEnabled) {
      dyn_->set_enabled(false);  // fresh hold at the current position
      dyn_->set_enabled(true);
      mode_display_ = static_cast<std::int8_t>(od_.get(od::kModesOfOperation));
      homing_active_ = false;
    } else if (state_ == Cia402State::kQuickStopActive) {
      dyn_->quick_stop();
    } else if (!powered(state_)) {
      dyn_->set_enabled(false);
    }
  }
  if (state_ == Cia402State::kOperationEnabled) {
    const auto mode = static_cast<std::int8_t>(od_.get(od::kModesOfOperation));
    if (mode != mode_display_) {
      mode_display_ = mode;
      dyn_->halt();
      homing_active_ = false;
      setpoint_ack_ = false;
    }
    if (c & cw::kHalt) {
      dyn_->halt();
    } else if (mode_display_ == static_cast<std::int8_t>(OperationMode::kProfilePosition)) {
      if (bit4_edge) {
        std::int64_t target = od_.get(od::kTargetPosition);
        if (c & cw::kRelative) target += std::llround(dyn_->demand_position_rad() * counts_per_rad());
        target = clip_to_limits(target);
        dyn_->move_to(rad(target), rad(od_.get(od::kProfileVelocity)),
                          rad(od_.get(od::kProfileAcceleration)));
        setpoint_ack_ = true;
      } else if (!(c & cw::kNewSetpoint)) {
        setpoint_ack_ = false;
      }
    } else if (mode_display_ == static_cast<std::int8_t>(OperationMode::kHoming) && bit4_edge) {
      homing_error_ = false;
      homing_attained_ = false;
      const auto method = static_cast<std::int8_t>(od_.get(od::kHomingMethod));
      if (method == dc::kHomingOnCurrentPosition) {
        dyn_->set_encoder_position(rad(od_.get(od::kHomeOffset)));
        homing_attained_ = true;
      } else if (method == dc::kHomingOnHomeSwitchPositive) {
        const double target = dyn_->measured_position_rad() +
                              (options_.home_switch_rad - dyn_->true_position_rad());
        dyn_->move_to(target, rad(od_.get(od::kHomingSpeedSwitch)),
                          rad(od_.get(od::kHomingAcceleration)));
        homing_active_ = true;
      } else {
        homing_error_ = true;
      }
    }
  }
  last_controlword_ = c;
}

void Cia402Slave::enter_fault(std::uint16_t code, std::uint8_t error_register, TimeNs now,
                              std::vector<CanFrame>* out) {
  (void)now;
  od_.set(od::kErrorCode, code);
  od_.set(od::kErrorRegister,
          od_.get(od::kErrorRegister) | error_register | dc::error_register::kGeneric);
  out->push_back(dc::make_emergency(options_.node_id, code,
                                    static_cast<std::uint8_t>(od_.get(od::kErrorRegister))));
  ++events_.emcy_sent;
  events_.last_emcy = code;
  if (state_ == Cia402State::kFaultReactionActive || state_ == Cia402State::kFault) return;
  if (state_ == Cia402State::kOperationEnabled || state_ == Cia402State::kQuickStopActive) {
    state_ = Cia402State::kFaultReactionActive;
    dyn_->quick_stop();
  } else {
    state_ = Cia402State::kFault;
    dyn_->set_enabled(false);
  }
  homing_active_ = false;
}

void Cia402Slave::inject_fault(std::uint16_t emcy_code, TimeNs now, std::vector<CanFrame>* out) {
  step_to(now);
  dyn_->inject_fault();
  enter_fault(emcy_code, dc::error_register::kManufacturer, now, out);
}

void Cia402Slave::power_off() {
  silent_ = true;
  dyn_->set_enabled(false);
}

void Cia402Slave::power_on() {
  silent_ = false;
  nmt_ = NmtState::kBootUp;
  power_cycled_ = true;
}

void Cia402Slave::advance(TimeNs now, std::vector<CanFrame>* out) {
  step_to(now);
  if (silent_) return;
  // Power-up: the constructor (or a power cycle) built the dictionary; send the boot-up message.
  if (nmt_ == NmtState::kBootUp) {
    boot(now, out, power_cycled_);
    power_cycled_ = false;
  }
  // Heartbeat producer.
  const TimeNs period = od_.get(od::kProducerHeartbeat) * kNsPerMs;
  if (period > 0 && now >= next_heartbeat_) {
    out->push_back(dc::make_heartbeat(options_.node_id, nmt_));
    next_heartbeat_ = std::max(next_heartbeat_ + period, now - period / 2 + period);
  }
  // Heartbeat consumer.
  const auto consumer = static_cast<std::uint32_t>(od_.get({od::kConsumerHeartbeat, 1}));
  const TimeNs timeout = static_cast<TimeNs>(consumer & od::kHeartbeatTimeMask) * kNsPerMs;
  if (timeout > 0 && master_heard_ && !heartbeat_lost_ && now - *master_heard_ > timeout) {
    heartbeat_lost_ = true;
    events_.heartbeat_lost_at = now;
    events_.stopped_at.reset();
    enter_fault(emcy::kHeartbeat, dc::error_register::kCommunication, now, out);
  }
  // Motion faults detected by the dynamics.
  if (dyn_->fault() != DriveFault::kNone && state_ != Cia402State::kFaultReactionActive &&
      state_ != Cia402State::kFault) {
    const std::uint16_t code = dyn_->fault() == DriveFault::kFollowingError ? emcy::kFollowingError
                               : dyn_->fault() == DriveFault::kHardLimit  ? emcy::kReferenceLimit
                                                                              : emcy::kGeneric;
    enter_fault(code, dc::error_register::kManufacturer, now, out);
  }
  if (homing_active_ && dyn_->target_reached()) {
    dyn_->set_encoder_position(rad(od_.get(od::kHomeOffset)));
    dyn_->halt();
    homing_active_ = false;
    homing_attained_ = true;
  }
  if (state_ == Cia402State::kFaultReactionActive && dyn_->target_reached()) {
    state_ = Cia402State::kFault;
    dyn_->set_enabled(false);
  }
  if (heartbeat_lost_ && !events_.stopped_at && dyn_->velocity_rad_s() == 0.0) {
    events_.stopped_at = now;
  }
  update_actuals();
}

std::uint16_t Cia402Slave::statusword() const {
  std::uint16_t s = dc::statusword_for(state_) | sw::kRemote;
  if (state_ == Cia402State::kReadyToSwitchOn || state_ == Cia402State::kSwitchedOn ||
      powered(state_)) {
    s |= sw::kVoltageEnabled;
  }
  if (internal_limit_) s |= sw::kInternalLimit;
  const bool at_rest = dyn_->target_reached();
  if (state_ == Cia402State::kOperationEnabled) {
    switch (static_cast<OperationMode>(mode_display_)) {
      case OperationMode::kProfilePosition:
        if (at_rest) s |= sw::kTargetReached;
        if (setpoint_ack_) s |= sw::kSetpointAcknowledge;
        break;
      case OperationMode::kCyclicSynchronousPosition: s |= sw::kTargetFollowed; break;
      case OperationMode::kHoming:
        if (!homing_active_) s |= sw::kTargetReached;
        if (homing_attained_) s |= sw::kHomingAttained;
        if (homing_error_) s |= sw::kHomingError;
        break;
      default: break;
    }
  } else if (state_ == Cia402State::kQuickStopActive && at_rest) {
    s |= sw::kTargetReached;
  }
  if (dyn_->fault() == DriveFault::kFollowingError) s |= sw::kFollowingError;
  return s;
}

void Cia402Slave::update_actuals() {
  const double cpr = counts_per_rad();
  od_.set(od::kStatusword, statusword());
  od_.set(od::kPositionActual, std::clamp(dyn_->encoder_counts(), kI32Min, kI32Max));
  od_.set(od::kVelocityActual, saturate_i32(dyn_->velocity_rad_s() * cpr));
  od_.set(od::kFollowingErrorActual, saturate_i32(dyn_->following_error_rad() * cpr));
  od_.set(od::kPositionDemand, saturate_i32(dyn_->demand_position_rad() * cpr));
  od_.set(od::kModesOfOperationDisplay, mode_display_);
}

void Cia402Slave::send_tpdos(std::vector<CanFrame>* out) {
  for (int p = 0; p < kPdoCount; ++p) {
    const auto ci = static_cast<std::uint16_t>(od::kTpdoCommunicationBase + p);
    const auto c = static_cast<std::uint32_t>(od_.get({ci, od::kPdoCobIdSub}));
    const auto type = od_.get({ci, od::kPdoTransmissionTypeSub});
    if ((c & cob::kPdoInvalid) || type == 0 || type > kMaxSynchronousType) continue;
    if (++sync_counter_[p] < type) continue;
    sync_counter_[p] = 0;
    CanFrame f;
    f.can_id = c & dc::kCanSffMask;
    const auto mi = static_cast<std::uint16_t>(od::kTpdoMappingBase + p);
    std::size_t byte = 0;
    for (std::uint8_t s = 1; s <= od_.get({mi, 0}); ++s) {
      const auto m = static_cast<std::uint32_t>(od_.get({mi, s}));
      const auto* e = od_.find(od::mapping_object(m));
      const std::size_t n = od::mapping_bits(m) / kBitsPerByte;
      if (e == nullptr || byte + n > dc::kCanMaxDlen) break;
      std::copy_n(e->value.begin(), std::min(n, e->value.size()), f.data.begin() + byte);
      byte += n;
    }
    f.len = static_cast<std::uint8_t>(byte);
    out->push_back(f);
    ++events_.tpdos;
  }
}

SlaveHost::SlaveHost(std::unique_ptr<dc::CanTransport> transport,
                     std::vector<Cia402SlaveOptions> slaves, int realtime_priority)
    : SlaveHost(std::move(transport), std::move(slaves), {}, nullptr, realtime_priority) {}

SlaveHost::SlaveHost(std::unique_ptr<dc::CanTransport> transport,
                     std::vector<Cia402SlaveOptions> slaves, std::vector<DriveDynamics*> external,
                     std::mutex* external_mutex, int realtime_priority)
    : transport_(std::move(transport)),
      mutex_(external_mutex ? external_mutex : &own_mutex_),
      realtime_priority_(realtime_priority) {
  if (!external.empty() && external.size() != slaves.size()) {
    throw std::invalid_argument("SlaveHost: external models must be one per slave");
  }
  if (!external.empty() && !external_mutex) {
    throw std::invalid_argument("SlaveHost: external models need their owner's mutex");
  }
  const TimeNs now = dc::steady_now_ns();
  for (size_t i = 0; i < slaves.size(); ++i) {
    slaves_.push_back(
        std::make_unique<Cia402Slave>(slaves[i], now, external.empty() ? nullptr : external[i]));
  }
  thread_ = std::thread([this] { run(); });
}

SlaveHost::~SlaveHost() {
  stop_.store(true);
  if (thread_.joinable()) thread_.join();
}

void SlaveHost::inject_fault(std::size_t i, std::uint16_t emcy_code) {
  std::vector<CanFrame> out;
  {
    std::lock_guard lock(*mutex_);
    slaves_.at(i)->inject_fault(emcy_code, dc::steady_now_ns(), &out);
  }
  for (const auto& f : out) transport_->send(f);
}

void SlaveHost::run() {
  (void)ptz::drivers::set_realtime_priority(realtime_priority_);
  std::vector<CanFrame> out;
  out.reserve(64);
  while (!stop_.load()) {
    CanFrame frame;
    auto status = transport_->receive(&frame, kHostPollNs);
    const TimeNs now = dc::steady_now_ns();
    out.clear();
    {
      std::lock_guard lock(*mutex_);
      // Every frame already waiting is taken before the slaves judge their timeouts: a real
      // drive's CAN controller receives in hardware, so a host thread the OS ran late must not
      // turn heartbeats that arrived in time into "heartbeat lost".
      int taken = 0;
      while (status == dc::TransportStatus::kOk) {
        for (auto& s : slaves_) s->on_frame(frame, now, &out);
        if (++taken == kMaxFramesPerAdvance) break;
        status = transport_->receive(&frame, 0);
      }
      for (auto& s : slaves_) s->advance(now, &out);
    }
    for (const auto& f : out) transport_->send(f);
  }
}

}  // namespace ptz::sim::canopen
