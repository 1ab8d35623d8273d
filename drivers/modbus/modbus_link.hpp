// One Modbus master link (TCP or RTU) over libmodbus 3.1.6, with the project's own timeout and
// reconnect policy instead of libmodbus's link recovery (MODBUS_ERROR_RECOVERY_NONE):
//   - every transaction runs against an absolute deadline: libmodbus's response timeout is set to
//     min(response_timeout, time left) before each request, and the byte timeout is 0 by default so
//     that the response timeout bounds the whole reply (libmodbus then never re-arms the timer);
//   - a timeout or a malformed reply on TCP closes the connection (a late reply would otherwise be
//     read as the answer to the next request); on RTU the input is flushed before the next request;
//   - a lost link is reconnected on a later call, never inside libmodbus, with exponential backoff
//     (reconnect_min_s doubling up to reconnect_max_s, reset by a successful transaction); calls
//     made while waiting for the backoff fail at once.
// Errors name the registers of the transaction (`what`), the link and the reason.
// Thread-safe: axes sharing one RTU bus share one link; calls are serialised by a mutex.
#pragma once

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "drivers/lifecycle.hpp"

typedef struct _modbus modbus_t;

namespace ptz::drivers::modbus {

enum class Transport { kTcp, kRtu };

struct LinkOptions {
  Transport transport = Transport::kTcp;
  // TCP
  std::string host = "127.0.0.1";
  int port = 502;
  // RTU (serial device path, e.g. /dev/ttyUSB0 or a pty slave /dev/pts/N)
  std::string device;
  int baud = 115200;
  char parity = 'N';  // N, E or O
  int data_bits = 8;
  int stop_bits = 1;
  // Timeouts (seconds). response_timeout_s bounds one transaction (and a TCP connect).
  double response_timeout_s = 0.05;
  // 0: the response timeout bounds the whole reply (recommended; libmodbus then never re-arms its
  // timer). > 0: libmodbus's inter-byte timeout after the first byte; a peer trickling bytes can
  // then stretch one transaction to response + (reply bytes x byte timeout), beyond the deadline.
  double byte_timeout_s = 0.0;
  double reconnect_min_s = 0.05;
  double reconnect_max_s = 2.0;

  // Throws std::invalid_argument naming the field.
  void check() const;
  std::string describe() const;  // "tcp 127.0.0.1:502" or "rtu /dev/pts/3 115200 8N1"
};

// A configured link address, "tcp:HOST:PORT" or "rtu:DEVICE:BAUD", into `options` (transport,
// host and port, or device and baud; the rest untouched). False, with `*why` ("expected
// tcp:HOST:PORT"), when it is neither.
bool parse_link_address(const std::string& address, LinkOptions* options, std::string* why);

enum class ErrorKind {
  kNone,
  kTimeout,    // no (complete) reply within the time allowed
  kException,  // the slave answered with a Modbus exception
  kBadReply,   // garbage: bad CRC, wrong transaction/unit/function, wrong length
  kLinkDown,   // connection lost / refused / device gone; reconnect pending
  kDeadline,   // the caller's deadline left no time to try
};
const char* to_string(ErrorKind kind);

struct LinkStatus {
  ErrorKind kind = ErrorKind::kNone;
  int exception_code = 0;  // Modbus exception code when kind == kException
  std::string message;     // names the registers, the link and the reason
  bool ok() const { return kind == ErrorKind::kNone; }
};

struct LinkCounters {
  std::uint64_t transactions = 0, failures = 0;
  std::uint64_t timeouts = 0, exceptions = 0, bad_replies = 0, link_drops = 0;
  std::uint64_t connects = 0, connect_failures = 0;
};

// Name of a Modbus exception code ("illegal data address").
const char* exception_name(int code);

class ModbusLink {
 public:
  explicit ModbusLink(LinkOptions options);
  ~ModbusLink();
  ModbusLink(const ModbusLink&) = delete;
  ModbusLink& operator=(const ModbusLink&) = delete;

  // Test and fuzz hook: a TCP-framed link over an already connected stream socket `fd` (e.g. one
  // end of a socketpair). The link owns fd; it never reconnects.
  static std::unique_ptr<ModbusLink> adopt_tcp_socket(int fd, LinkOptions options);

  const LinkOptions& options() const { return options_; }

  // Connects now if not connected (bounded by the response timeout). Configuration time.
  LinkStatus connect(TimeNs deadline_ns);
  bool connected() const;
  void close();

  // Reads `count` registers from `address` of unit `unit` (holding registers, or input registers
  // when `input`), into dest. With byte_timeout_s == 0 it returns by deadline_ns plus scheduling
  // slack: a reconnect and the transaction each get min(response_timeout_s, time left); it returns
  // at once when less than 0.2 ms is left or while a reconnect backoff runs.
  LinkStatus read(int unit, bool input, std::uint16_t address, int count, std::uint16_t* dest,
                  std::string_view what, TimeNs deadline_ns);
  // Writes `count` registers (FC 06 for one, FC 16 for several).
  LinkStatus write(int unit, std::uint16_t address, int count, const std::uint16_t* src,
                   std::string_view what, TimeNs deadline_ns);

  LinkCounters counters() const;

 private:
  enum class Op { kRead, kReadInput, kWrite };
  LinkStatus transact(Op op, int unit, std::uint16_t address, int count, std::uint16_t* data,
                      std::string_view what, TimeNs deadline_ns);
  LinkStatus connect_locked(TimeNs now_ns, TimeNs deadline_ns);
  void close_locked();
  void drop_link_locked(TimeNs now_ns);
  bool set_timeouts_locked(TimeNs budget_ns);

  LinkOptions options_;
  mutable std::mutex mutex_;
  modbus_t* ctx_ = nullptr;
  bool connected_ = false;
  bool adopted_ = false;        // adopt_tcp_socket(): no reconnect
  bool flush_pending_ = false;  // RTU: discard stale input before the next request
  TimeNs next_connect_ns_ = 0;
  double backoff_s_ = 0.0;
  LinkCounters counters_;
};

// Steady-clock now in ns (the project's clock).
TimeNs steady_now_ns();

}  // namespace ptz::drivers::modbus
