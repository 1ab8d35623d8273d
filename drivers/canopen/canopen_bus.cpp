#include "drivers/canopen/canopen_bus.hpp"

#include <pthread.h>
#include <sched.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "drivers/canopen/udp_transport.hpp"

namespace ptz::drivers::canopen {
namespace {
constexpr TimeNs kNsPerS = 1'000'000'000;
constexpr TimeNs kReceivePollNs = 50'000'000;  // receive thread checks for stop this often
constexpr double kMinSyncHz = 1.0;
constexpr double kMaxSyncHz = 1000.0;

void sleep_until_ns(TimeNs t) {
  timespec ts{static_cast<time_t>(t / kNsPerS), static_cast<long>(t % kNsPerS)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}
}  // namespace

void CanopenBusOptions::check() const {
  if (realtime_priority < 0 || realtime_priority > 99) {
    throw std::invalid_argument("CanopenBusOptions.realtime_priority: must be in [0, 99]");
  }
  if (!(sync_hz >= kMinSyncHz && sync_hz <= kMaxSyncHz)) {
    throw std::invalid_argument("CanopenBusOptions.sync_hz: must be in [1, 1000]");
  }
  if (master_node_id < kMinNodeId || master_node_id > kMaxNodeId) {
    throw std::invalid_argument("CanopenBusOptions.master_node_id: must be in [1, 127]");
  }
  if (!(heartbeat_period_s >= 0.001 && heartbeat_period_s <= 10.0)) {
    throw std::invalid_argument("CanopenBusOptions.heartbeat_period_s: must be in [0.001, 10]");
  }
}

CanopenBus::CanopenBus(std::unique_ptr<CanTransport> transport, const CanopenBusOptions& options)
    : transport_(std::move(transport)), options_(options) {
  options_.check();
  if (!transport_) throw std::invalid_argument("CanopenBus: null transport");
  sync_period_ns_ = static_cast<TimeNs>(std::llround(static_cast<double>(kNsPerS) / options_.sync_hz));
  for (auto& s : sdo_) s = std::make_unique<SdoSlot>();
  const TimeNs now = steady_now_ns();
  last_sync_ns_.store(now);
  next_sync_ns_.store(now + sync_period_ns_);
  receive_thread_ = std::thread([this] { receive_loop(); });
  cycle_thread_ = std::thread([this] { cycle_loop(); });
}

CanopenBus::~CanopenBus() {
  stop_.store(true);
  if (cycle_thread_.joinable()) cycle_thread_.join();
  if (receive_thread_.joinable()) receive_thread_.join();
}

void CanopenBus::attach(CanopenNode* node) {
  std::lock_guard lock(nodes_mutex_);
  for (auto* n : nodes_) {
    if (n->node_id() == node->node_id()) {
      throw std::invalid_argument("CanopenBus: node id " + std::to_string(node->node_id()) +
                                  " attached twice");
    }
  }
  nodes_.push_back(node);
}

void CanopenBus::detach(CanopenNode* node) {
  std::lock_guard lock(nodes_mutex_);
  std::erase(nodes_, node);
}

TransportStatus CanopenBus::nmt(NmtCommand command, std::uint8_t node) {
  return transport_->send(make_nmt(command, node));
}

SdoResult CanopenBus::sdo_upload(std::uint8_t node, ObjectAddress at, TimeNs timeout_ns) {
  SdoSlot& slot = *sdo_.at(node);
  std::lock_guard call(slot.call_mutex);
  CanFrame first;
  {
    std::lock_guard lock(slot.mutex);
    first = slot.transfer.begin_upload(node, at);
  }
  return run_sdo(node, first, timeout_ns);
}

SdoResult CanopenBus::sdo_download(std::uint8_t node, ObjectAddress at,
                                   std::span<const std::uint8_t> data, TimeNs timeout_ns) {
  SdoSlot& slot = *sdo_.at(node);
  std::lock_guard call(slot.call_mutex);
  CanFrame first;
  {
    std::lock_guard lock(slot.mutex);
    first = slot.transfer.begin_download(node, at, data);
  }
  return run_sdo(node, first, timeout_ns);
}

SdoResult CanopenBus::run_sdo(std::uint8_t node, const CanFrame& first, TimeNs timeout_ns) {
  SdoSlot& slot = *sdo_.at(node);
  counters_.sdo_requests.fetch_add(1, std::memory_order_relaxed);
  std::unique_lock lock(slot.mutex);
  slot.finished = false;
  slot.progressed = false;
  if (transport_->send(first) != TransportStatus::kOk) {
    slot.transfer.on_timeout();  // back to idle
    SdoResult r;
    r.status = SdoStatus::kTransportError;
    counters_.sdo_failures.fetch_add(1, std::memory_order_relaxed);
    return r;
  }
  for (;;) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(timeout_ns);
    const bool woke = slot.done_cv.wait_until(lock, deadline, [&] { return slot.finished || slot.progressed; });
    if (!woke) {
      transport_->send(slot.transfer.on_timeout());
      counters_.sdo_failures.fetch_add(1, std::memory_order_relaxed);
      return slot.transfer.take_result();
    }
    if (slot.finished) break;
    slot.progressed = false;  // a segment: restart the timeout
  }
  SdoResult r = slot.transfer.take_result();
  if (!r.ok()) counters_.sdo_failures.fetch_add(1, std::memory_order_relaxed);
  return r;
}

void CanopenBus::receive_loop() {
  if (!set_realtime_priority(options_.realtime_priority)) counters_.realtime_refused.store(true);
  while (!stop_.load()) {
    CanFrame frame;
    const TransportStatus status = transport_->receive(&frame, kReceivePollNs);
    if (status == TransportStatus::kErrorFrame) {
      counters_.error_frames.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    if (status == TransportStatus::kBusOff) {
      counters_.bus_off.store(true);
      continue;
    }
    if (status != TransportStatus::kOk) continue;
    if (counters_.bus_off.load()) counters_.bus_off.store(false);  // traffic again: recovered
    const TimeNs now = steady_now_ns();
    const CobId c = split_cob_id(frame.id());
    if (c.function == cob::kTsdoBase && c.node >= kMinNodeId) {
      SdoSlot& slot = *sdo_[c.node];
      std::lock_guard lock(slot.mutex);
      CanFrame out;
      switch (slot.transfer.on_frame(frame, &out)) {
        case SdoTransfer::Step::kIgnore: break;
        case SdoTransfer::Step::kSend:
          transport_->send(out);
          slot.progressed = true;
          slot.done_cv.notify_all();
          break;
        case SdoTransfer::Step::kDone:
          slot.finished = true;
          slot.done_cv.notify_all();
          break;
        case SdoTransfer::Step::kFailed:
          if (slot.transfer.send_abort()) transport_->send(out);
          slot.finished = true;
          slot.done_cv.notify_all();
          break;
      }
      continue;
    }
    std::lock_guard lock(nodes_mutex_);
    for (auto* n : nodes_) {
      if (n->node_id() == c.node) n->on_frame(frame, now);
    }
  }
}

void CanopenBus::cycle_loop() {
  if (!set_realtime_priority(options_.realtime_priority)) counters_.realtime_refused.store(true);
  const TimeNs heartbeat_period =
      static_cast<TimeNs>(std::llround(options_.heartbeat_period_s * static_cast<double>(kNsPerS)));
  TimeNs next = next_sync_ns_.load();
  TimeNs next_heartbeat = next;
  TimeNs last_heartbeat = 0;  // 0: none sent since the heartbeat was (re-)enabled
  while (!stop_.load()) {
    sleep_until_ns(next);
    const TimeNs now = steady_now_ns();
    if (sync_enabled_.load()) {
      {
        std::lock_guard lock(nodes_mutex_);
        for (auto* n : nodes_) n->before_sync(next, *transport_);
      }
      // From here on a new set-point goes out with the next cycle.
      next_sync_ns_.store(next + sync_period_ns_, std::memory_order_release);
      last_sync_ns_.store(steady_now_ns(), std::memory_order_release);
      if (transport_->send(make_sync()) == TransportStatus::kOk) {
        counters_.syncs.fetch_add(1, std::memory_order_relaxed);
      } else {
        counters_.sync_send_failures.fetch_add(1, std::memory_order_relaxed);
      }
    }
    if (!heartbeat_enabled_.load()) last_heartbeat = 0;
    if (heartbeat_enabled_.load() && now >= next_heartbeat) {
      transport_->send(make_heartbeat(options_.master_node_id, NmtState::kOperational));
      counters_.heartbeats_sent.fetch_add(1, std::memory_order_relaxed);
      const TimeNs sent = steady_now_ns();
      if (last_heartbeat > 0 && sent - last_heartbeat > counters_.heartbeat_gap_max_ns.load()) {
        counters_.heartbeat_gap_max_ns.store(sent - last_heartbeat);  // this thread only writes it
      }
      last_heartbeat = sent;
      next_heartbeat += heartbeat_period;
      if (next_heartbeat <= now) next_heartbeat = now + heartbeat_period;
    }
    next += sync_period_ns_;
    const TimeNs after = steady_now_ns();
    if (after >= next) {  // overran a whole period: count it and re-phase
      counters_.cycle_overruns.fetch_add(1, std::memory_order_relaxed);
      next = after + sync_period_ns_;
    }
    next_sync_ns_.store(next, std::memory_order_release);
  }
}

}  // namespace ptz::drivers::canopen
