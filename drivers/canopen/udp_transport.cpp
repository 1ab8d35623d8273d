#include "drivers/canopen/udp_transport.hpp"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace ptz::drivers::canopen {
namespace {

constexpr std::size_t kMaxHubPeers = 64;
constexpr int kHubPollMs = 200;
constexpr TimeNs kNsPerMs = 1'000'000;

std::runtime_error os_error(const std::string& what) {
  return std::runtime_error(what + ": " + std::strerror(errno));
}

sockaddr_in make_address(const std::string& address, std::uint16_t port, const char* where) {
  sockaddr_in sa{};
  sa.sin_family = AF_INET;
  sa.sin_port = htons(port);
  if (inet_pton(AF_INET, address.c_str(), &sa.sin_addr) != 1) {
    throw std::invalid_argument(std::string(where) + ": not an IPv4 address: '" + address + "'");
  }
  return sa;
}

}  // namespace

TimeNs steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

const char* to_string(TransportStatus status) {
  switch (status) {
    case TransportStatus::kOk: return "ok";
    case TransportStatus::kTimeout: return "timeout";
    case TransportStatus::kWouldBlock: return "would block (queue full, frame dropped)";
    case TransportStatus::kErrorFrame: return "error frame";
    case TransportStatus::kBusOff: return "bus off";
    case TransportStatus::kError: return "OS error";
  }
  return "invalid";
}

void UdpTransportOptions::check() const {
  sockaddr_in sa{};
  if (inet_pton(AF_INET, hub_address.c_str(), &sa.sin_addr) != 1) {
    throw std::invalid_argument("UdpTransportOptions.hub_address: not an IPv4 address: '" +
                                hub_address + "'");
  }
  if (hub_port == 0) throw std::invalid_argument("UdpTransportOptions.hub_port: must be > 0");
  if (receive_buffer_bytes <= 0) {
    throw std::invalid_argument("UdpTransportOptions.receive_buffer_bytes: must be > 0");
  }
}

UdpCanTransport::UdpCanTransport(const UdpTransportOptions& options) : options_(options) {
  options_.check();
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw os_error("UdpCanTransport: socket");
  ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &options_.receive_buffer_bytes,
               sizeof(options_.receive_buffer_bytes));
  sockaddr_in local = make_address(options_.hub_address, 0, "UdpCanTransport");
  sockaddr_in hub = make_address(options_.hub_address, options_.hub_port, "UdpCanTransport");
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&local), sizeof(local)) != 0 ||
      ::connect(fd_, reinterpret_cast<sockaddr*>(&hub), sizeof(hub)) != 0) {
    const auto err = os_error("UdpCanTransport: bind/connect to hub " + options_.hub_address + ":" +
                              std::to_string(options_.hub_port));
    ::close(fd_);
    throw err;
  }
  socklen_t len = sizeof(local);
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&local), &len);
  local_port_ = ntohs(local.sin_port);
  announce();
}

UdpCanTransport::~UdpCanTransport() {
  if (fd_ >= 0) ::close(fd_);
}

void UdpCanTransport::announce() {
  // Empty datagram: "I am on the bus". Errors (hub not up yet) are retried by the keep-alive.
  (void)::send(fd_, nullptr, 0, MSG_DONTWAIT);
  last_sent_ns_.store(steady_now_ns());
}

std::string UdpCanTransport::describe() const {
  return "udp 127.0.0.1:" + std::to_string(local_port_) + " via hub " + options_.hub_address + ":" +
         std::to_string(options_.hub_port);
}

TransportStatus UdpCanTransport::send(const CanFrame& frame) {
  std::array<std::uint8_t, kCanFrameBytes> bytes;
  encode_frame(frame, bytes);
  const ssize_t n = ::send(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT);
  if (n == static_cast<ssize_t>(bytes.size())) {
    counters_.sent.fetch_add(1, std::memory_order_relaxed);
    last_sent_ns_.store(steady_now_ns(), std::memory_order_relaxed);
    return TransportStatus::kOk;
  }
  counters_.last_errno.store(errno);
  if (errno == EAGAIN || errno == EWOULDBLOCK || errno == ENOBUFS) {
    counters_.send_would_block.fetch_add(1, std::memory_order_relaxed);
    return TransportStatus::kWouldBlock;
  }
  // ECONNREFUSED: the hub is not (yet) there — like a CAN bus with nobody to acknowledge.
  counters_.send_errors.fetch_add(1, std::memory_order_relaxed);
  return TransportStatus::kError;
}

TransportStatus UdpCanTransport::receive(CanFrame* frame, TimeNs timeout_ns) {
  const TimeNs deadline = steady_now_ns() + (timeout_ns > 0 ? timeout_ns : 0);
  for (;;) {
    const TimeNs now = steady_now_ns();
    if (now - last_sent_ns_.load(std::memory_order_relaxed) > kUdpKeepAliveNs) announce();
    std::array<std::uint8_t, kCanFrameBytes + 1> bytes;  // +1 detects oversized datagrams
    const ssize_t n = ::recv(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT);
    if (n > 0) {
      const auto decoded = decode_frame(std::span<const std::uint8_t>(bytes.data(), n));
      if (decoded.status == FrameDecodeStatus::kOk) {
        *frame = decoded.frame;
        counters_.received.fetch_add(1, std::memory_order_relaxed);
        return TransportStatus::kOk;
      }
      counters_.malformed.fetch_add(1, std::memory_order_relaxed);
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
      counters_.last_errno.store(errno);
      if (errno != ECONNREFUSED) {
        counters_.receive_errors.fetch_add(1, std::memory_order_relaxed);
        return TransportStatus::kError;
      }
      // ICMP port unreachable from the hub: it is not running; keep waiting.
    }
    const TimeNs left = deadline - steady_now_ns();
    if (left <= 0) return TransportStatus::kTimeout;
    pollfd pfd{fd_, POLLIN, 0};
    const int wait_ms = static_cast<int>((left + kNsPerMs - 1) / kNsPerMs);
    const int keepalive_ms = static_cast<int>(kUdpKeepAliveNs / kNsPerMs);
    ::poll(&pfd, 1, wait_ms < keepalive_ms ? wait_ms : keepalive_ms);
  }
}

UdpCanHub::UdpCanHub(std::uint16_t port, const std::string& address, int realtime_priority) {
  sockaddr_in sa = make_address(address, port, "UdpCanHub");
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) throw os_error("UdpCanHub: socket");
  const int buffer = 1 << 20;
  ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &buffer, sizeof(buffer));
  if (::bind(fd_, reinterpret_cast<sockaddr*>(&sa), sizeof(sa)) != 0) {
    const auto err = os_error("UdpCanHub: bind " + address + ":" + std::to_string(port));
    ::close(fd_);
    throw err;
  }
  socklen_t len = sizeof(sa);
  ::getsockname(fd_, reinterpret_cast<sockaddr*>(&sa), &len);
  port_ = ntohs(sa.sin_port);
  wake_fd_ = ::eventfd(0, EFD_CLOEXEC);
  thread_ = std::thread([this, realtime_priority] {
    (void)set_realtime_priority(realtime_priority);
    run();
  });
}

UdpCanHub::~UdpCanHub() {
  const std::uint64_t one = 1;
  (void)!::write(wake_fd_, &one, sizeof(one));
  if (thread_.joinable()) thread_.join();
  ::close(wake_fd_);
  ::close(fd_);
}

std::size_t UdpCanHub::peer_count() const {
  std::lock_guard lock(mutex_);
  return peers_.size();
}

void UdpCanHub::run() {
  for (;;) {
    pollfd pfds[2] = {{fd_, POLLIN, 0}, {wake_fd_, POLLIN, 0}};
    if (::poll(pfds, 2, kHubPollMs) < 0 && errno != EINTR) return;
    if (pfds[1].revents & POLLIN) return;
    if (!(pfds[0].revents & POLLIN)) continue;
    std::array<std::uint8_t, kCanFrameBytes + 1> bytes;
    sockaddr_in from{};
    socklen_t from_len = sizeof(from);
    const ssize_t n = ::recvfrom(fd_, bytes.data(), bytes.size(), MSG_DONTWAIT,
                                 reinterpret_cast<sockaddr*>(&from), &from_len);
    if (n < 0) continue;
    const TimeNs now = steady_now_ns();
    std::lock_guard lock(mutex_);
    // Register / refresh the sender; expire the silent.
    bool known = false;
    for (auto& p : peers_) {
      if (p.addr == from.sin_addr.s_addr && p.port == from.sin_port) {
        p.last_heard_ns = now;
        known = true;
      }
    }
    std::erase_if(peers_, [now](const Peer& p) { return now - p.last_heard_ns > kUdpPeerExpiryNs; });
    if (!known && peers_.size() < kMaxHubPeers) {
      peers_.push_back({from.sin_addr.s_addr, from.sin_port, now});
    }
    if (n == 0) continue;  // announcement
    if (decode_frame(std::span<const std::uint8_t>(bytes.data(), n)).status !=
        FrameDecodeStatus::kOk) {
      malformed_.fetch_add(1);
      continue;
    }
    if (muted_.load()) continue;
    for (const auto& p : peers_) {
      if (p.addr == from.sin_addr.s_addr && p.port == from.sin_port) continue;
      sockaddr_in to{};
      to.sin_family = AF_INET;
      to.sin_addr.s_addr = p.addr;
      to.sin_port = p.port;
      ::sendto(fd_, bytes.data(), kCanFrameBytes, MSG_DONTWAIT, reinterpret_cast<sockaddr*>(&to),
               sizeof(to));
    }
    forwarded_.fetch_add(1);
  }
}

}  // namespace ptz::drivers::canopen
