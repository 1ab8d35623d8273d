// One CANopen network as seen by the master (the daemon): a transport, a receive thread that
// dispatches frames to the attached nodes, a cycle thread that produces SYNC at `sync_hz`
// (absolute-deadline sleeps, overruns counted; each cycle the nodes' RPDOs go out just before the
// SYNC so a drive applies them at that SYNC) and the master's heartbeat, and blocking SDO requests
// bounded by a timeout (one transfer per node at a time).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <span>
#include <thread>
#include <vector>

#include "drivers/canopen/nmt.hpp"
#include "drivers/canopen/sdo_client.hpp"
#include "drivers/canopen/transport.hpp"

namespace ptz::drivers::canopen {

struct CanopenBusOptions {
  double sync_hz = 100.0;
  std::uint8_t master_node_id = 0x7F;  // the master's heartbeat id (drives consume it)
  double heartbeat_period_s = 0.01;    // master heartbeat period
  // SCHED_FIFO priority for the cycle and receive threads (1..99; 0: normal scheduling). Needs
  // CAP_SYS_NICE; when refused the threads run normally and counters().realtime_refused is set.
  int realtime_priority = 0;
  void check() const;  // throws std::invalid_argument naming the field
};

// What a bus calls back. on_frame() runs in the receive thread, before_sync() in the cycle thread;
// both must be quick and must not block.
class CanopenNode {
 public:
  virtual ~CanopenNode() = default;
  virtual std::uint8_t node_id() const = 0;
  virtual void on_frame(const CanFrame& frame, TimeNs received_ns) = 0;
  virtual void before_sync(TimeNs sync_ns, CanTransport& transport) = 0;
};

struct BusCounters {
  std::atomic<std::uint64_t> syncs{0};
  std::atomic<std::uint64_t> cycle_overruns{0};
  std::atomic<std::uint64_t> sync_send_failures{0};
  std::atomic<std::uint64_t> heartbeats_sent{0};
  // Longest time between two master heartbeats sent (not counting a silence set by
  // set_heartbeat_enabled): how near this host came to the drives' consumer time.
  std::atomic<std::int64_t> heartbeat_gap_max_ns{0};
  std::atomic<std::uint64_t> sdo_requests{0};
  std::atomic<std::uint64_t> sdo_failures{0};
  std::atomic<std::uint64_t> error_frames{0};
  std::atomic<bool> bus_off{false};
  std::atomic<bool> realtime_refused{false};
};

class CanopenBus {
 public:
  CanopenBus(std::unique_ptr<CanTransport> transport, const CanopenBusOptions& options);
  ~CanopenBus();
  CanopenBus(const CanopenBus&) = delete;
  CanopenBus& operator=(const CanopenBus&) = delete;

  // Nodes must outlive the bus or detach first. attach/detach are not for the cycle.
  void attach(CanopenNode* node);
  void detach(CanopenNode* node);

  // Blocking SDO transfers (configuration time, or occasional cyclic use): each reply must come
  // within `timeout_ns`. Thread-safe; transfers to one node are serialised.
  SdoResult sdo_upload(std::uint8_t node, ObjectAddress at, TimeNs timeout_ns);
  SdoResult sdo_download(std::uint8_t node, ObjectAddress at, std::span<const std::uint8_t> data,
                         TimeNs timeout_ns);
  TransportStatus nmt(NmtCommand command, std::uint8_t node);

  const CanopenBusOptions& options() const { return options_; }
  TimeNs sync_period_ns() const { return sync_period_ns_; }
  // Time the most recent SYNC was sent (the measurement time of the TPDOs answering it).
  TimeNs last_sync_ns() const { return last_sync_ns_.load(std::memory_order_acquire); }
  // Scheduled time of the next SYNC.
  TimeNs next_sync_ns() const { return next_sync_ns_.load(std::memory_order_acquire); }
  const BusCounters& counters() const { return counters_; }
  CanTransport& transport() { return *transport_; }

  // Fault injection (tests): stop producing the master heartbeat / SYNC, as if the daemon hung.
  void set_heartbeat_enabled(bool enabled) { heartbeat_enabled_.store(enabled); }
  void set_sync_enabled(bool enabled) { sync_enabled_.store(enabled); }

 private:
  struct SdoSlot {
    std::mutex call_mutex;  // one transfer per node
    std::mutex mutex;       // protects the fields below
    std::condition_variable done_cv;
    SdoTransfer transfer;
    bool finished = false;
    bool progressed = false;  // a reply arrived (restarts the timeout)
  };
  SdoResult run_sdo(std::uint8_t node, const CanFrame& first, TimeNs timeout_ns);
  void receive_loop();
  void cycle_loop();

  std::unique_ptr<CanTransport> transport_;
  CanopenBusOptions options_;
  TimeNs sync_period_ns_;
  std::mutex nodes_mutex_;
  std::vector<CanopenNode*> nodes_;
  std::array<std::unique_ptr<SdoSlot>, kMaxNodeId + 1> sdo_;
  std::atomic<TimeNs> last_sync_ns_{0}, next_sync_ns_{0};
  std::atomic<bool> heartbeat_enabled_{true}, sync_enabled_{true};
  std::atomic<bool> stop_{false};
  BusCounters counters_;
  std::thread receive_thread_, cycle_thread_;
};

}  // namespace ptz::drivers::canopen
