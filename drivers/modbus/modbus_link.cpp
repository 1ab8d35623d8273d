#include "drivers/modbus/modbus_link.hpp"

#include <modbus/modbus.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>

namespace ptz::drivers::modbus {

namespace {

constexpr TimeNs kNsPerUs = 1'000;
// Less time than this left before the deadline: do not start a transaction.
constexpr TimeNs kMinBudgetNs = 200'000;
constexpr int kMaxUnitId = 247;
constexpr int kMaxTcpPort = 65535;

TimeNs seconds_to_ns(double s) { return static_cast<TimeNs>(std::llround(s * 1e9)); }

std::string format_ms(TimeNs ns) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f ms", static_cast<double>(ns) / 1e6);
  return buf;
}

std::string format_address(std::uint16_t address, int count) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "@0x%04X x%d", address, count);
  return buf;
}

bool is_bad_reply_errno(int e) {
  return e == EMBBADCRC || e == EMBBADDATA || e == EMBBADEXC || e == EMBUNKEXC || e == EMBMDATA ||
         e == EMBBADSLAVE;
}

}  // namespace

TimeNs steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

const char* to_string(ErrorKind kind) {
  switch (kind) {
    case ErrorKind::kNone:
      return "ok";
    case ErrorKind::kTimeout:
      return "timeout";
    case ErrorKind::kException:
      return "exception";
    case ErrorKind::kBadReply:
      return "bad reply";
    case ErrorKind::kLinkDown:
      return "link down";
    case ErrorKind::kDeadline:
      return "deadline";
  }
  return "invalid";
}

const char* exception_name(int code) {
  switch (code) {
    case MODBUS_EXCEPTION_ILLEGAL_FUNCTION:
      return "illegal function";
    case MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS:
      return "illegal data address";
    case MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE:
      return "illegal data value";
    case MODBUS_EXCEPTION_SLAVE_OR_SERVER_FAILURE:
      return "slave device failure";
    case MODBUS_EXCEPTION_ACKNOWLEDGE:
      return "acknowledge";
    case MODBUS_EXCEPTION_SLAVE_OR_SERVER_BUSY:
      return "slave device busy";
    case MODBUS_EXCEPTION_NEGATIVE_ACKNOWLEDGE:
      return "negative acknowledge";
    case MODBUS_EXCEPTION_MEMORY_PARITY:
      return "memory parity error";
    case MODBUS_EXCEPTION_GATEWAY_PATH:
      return "gateway path unavailable";
    case MODBUS_EXCEPTION_GATEWAY_TARGET:
      return "gateway target failed to respond";
    default:
      return "unknown exception";
  }
}

bool parse_link_address(const std::string& address, LinkOptions* options, std::string* why) {
  // Digits only, 1..max.
  auto number = [](const std::string& text, long max, long* out) {
    if (text.empty() || text.size() > 8) return false;
    long v = 0;
    for (char c : text) {
      if (c < '0' || c > '9') return false;
      v = v * 10 + (c - '0');
    }
    if (v < 1 || v > max) return false;
    *out = v;
    return true;
  };
  constexpr long kMaxPort = 65535, kMaxBaud = 10'000'000;
  const size_t last = address.rfind(':');
  long n = 0;
  if (address.rfind("tcp:", 0) == 0) {
    if (last <= 4 || !number(address.substr(last + 1), kMaxPort, &n)) {
      *why = "expected tcp:HOST:PORT";
      return false;
    }
    options->transport = Transport::kTcp;
    options->host = address.substr(4, last - 4);
    options->port = static_cast<int>(n);
    return true;
  }
  if (address.rfind("rtu:", 0) == 0) {
    if (last <= 4 || !number(address.substr(last + 1), kMaxBaud, &n)) {
      *why = "expected rtu:/dev/DEVICE:BAUD";
      return false;
    }
    options->transport = Transport::kRtu;
    options->device = address.substr(4, last - 4);
    options->baud = static_cast<int>(n);
    return true;
  }
  *why = "expected tcp:HOST:PORT or rtu:DEVICE:BAUD";
  return false;
}

void LinkOptions::check() const {
  auto bad = [](const std::string& field, const std::string& why) {
    throw std::invalid_argument("modbus link: " + field + " " + why);
  };
  if (transport == Transport::kTcp) {
    if (host.empty()) bad("host", "is empty");
    if (port <= 0 || port > kMaxTcpPort) bad("port", "must be in 1..65535");
  } else {
    if (device.empty()) bad("device", "is empty (RTU needs a serial device path)");
    if (baud <= 0) bad("baud", "must be positive");
    if (parity != 'N' && parity != 'E' && parity != 'O') bad("parity", "must be N, E or O");
    if (data_bits < 5 || data_bits > 8) bad("data_bits", "must be in 5..8");
    if (stop_bits != 1 && stop_bits != 2) bad("stop_bits", "must be 1 or 2");
  }
  if (!(response_timeout_s >= 0.001 && response_timeout_s <= 10.0)) {
    bad("response_timeout_s", "must be in [0.001, 10] s");
  }
  if (!(byte_timeout_s >= 0.0 && byte_timeout_s <= response_timeout_s)) {
    bad("byte_timeout_s", "must be in [0, response_timeout_s]");
  }
  if (!(reconnect_min_s > 0.0 && reconnect_max_s >= reconnect_min_s)) {
    bad("reconnect_min_s/reconnect_max_s", "must satisfy 0 < min <= max");
  }
}

std::string LinkOptions::describe() const {
  if (transport == Transport::kTcp) return "tcp " + host + ":" + std::to_string(port);
  return "rtu " + device + " " + std::to_string(baud) + " " + std::to_string(data_bits) + parity +
         std::to_string(stop_bits);
}

ModbusLink::ModbusLink(LinkOptions options) : options_(std::move(options)) {
  options_.check();
  if (options_.transport == Transport::kTcp) {
    ctx_ = modbus_new_tcp(options_.host.c_str(), options_.port);
  } else {
    ctx_ = modbus_new_rtu(options_.device.c_str(), options_.baud, options_.parity,
                          options_.data_bits, options_.stop_bits);
  }
  if (!ctx_) {
    throw std::runtime_error("modbus link " + options_.describe() +
                             ": cannot create libmodbus context: " + modbus_strerror(errno));
  }
  // Our own recovery policy; libmodbus must never sleep, flush or reconnect on its own.
  modbus_set_error_recovery(ctx_, MODBUS_ERROR_RECOVERY_NONE);
}

ModbusLink::~ModbusLink() {
  if (ctx_) {
    close_locked();
    modbus_free(ctx_);
  }
}

std::unique_ptr<ModbusLink> ModbusLink::adopt_tcp_socket(int fd, LinkOptions options) {
  options.transport = Transport::kTcp;
  auto link = std::make_unique<ModbusLink>(std::move(options));
  modbus_set_socket(link->ctx_, fd);
  link->connected_ = true;
  link->adopted_ = true;
  return link;
}

bool ModbusLink::connected() const {
  std::lock_guard lock(mutex_);
  return connected_;
}

void ModbusLink::close() {
  std::lock_guard lock(mutex_);
  close_locked();
}

void ModbusLink::close_locked() {
  if (connected_) modbus_close(ctx_);
  connected_ = false;
}

LinkCounters ModbusLink::counters() const {
  std::lock_guard lock(mutex_);
  return counters_;
}

bool ModbusLink::set_timeouts_locked(TimeNs budget_ns) {
  const TimeNs response_ns = std::min(seconds_to_ns(options_.response_timeout_s), budget_ns);
  if (response_ns < kMinBudgetNs) return false;
  const auto us = static_cast<std::uint32_t>(response_ns / kNsPerUs);
  modbus_set_response_timeout(ctx_, us / 1'000'000u, us % 1'000'000u);
  const auto byte_us =
      static_cast<std::uint32_t>(seconds_to_ns(options_.byte_timeout_s) / kNsPerUs);
  modbus_set_byte_timeout(ctx_, byte_us / 1'000'000u, byte_us % 1'000'000u);
  return true;
}

LinkStatus ModbusLink::connect(TimeNs deadline_ns) {
  std::lock_guard lock(mutex_);
  if (connected_) return {};
  return connect_locked(steady_now_ns(), deadline_ns);
}

LinkStatus ModbusLink::connect_locked(TimeNs now_ns, TimeNs deadline_ns) {
  const std::string where = options_.describe();
  if (adopted_) return {ErrorKind::kLinkDown, 0, where + ": adopted socket is closed"};
  if (now_ns < next_connect_ns_) {
    return {ErrorKind::kLinkDown, 0,
            where + ": link down, reconnect in " + format_ms(next_connect_ns_ - now_ns)};
  }
  if (!set_timeouts_locked(deadline_ns - now_ns)) {
    return {ErrorKind::kDeadline, 0, where + ": no time left to connect"};
  }
  if (modbus_connect(ctx_) == 0) {
    connected_ = true;
    flush_pending_ = options_.transport == Transport::kRtu;
    ++counters_.connects;
    return {};
  }
  const int err = errno;
  modbus_close(ctx_);  // release a half-open socket or device
  ++counters_.connect_failures;
  backoff_s_ = backoff_s_ <= 0.0 ? options_.reconnect_min_s
                                 : std::min(2.0 * backoff_s_, options_.reconnect_max_s);
  next_connect_ns_ = steady_now_ns() + seconds_to_ns(backoff_s_);
  return {ErrorKind::kLinkDown, 0,
          where + ": connect failed: " + modbus_strerror(err) + " (retry in " +
              format_ms(seconds_to_ns(backoff_s_)) + ")"};
}

void ModbusLink::drop_link_locked(TimeNs now_ns) {
  close_locked();
  ++counters_.link_drops;
  // First reconnect right away (the peer may already be back); connect failures then back off.
  next_connect_ns_ = now_ns + seconds_to_ns(backoff_s_);
}

LinkStatus ModbusLink::read(int unit, bool input, std::uint16_t address, int count,
                            std::uint16_t* dest, std::string_view what, TimeNs deadline_ns) {
  return transact(input ? Op::kReadInput : Op::kRead, unit, address, count, dest, what,
                  deadline_ns);
}

LinkStatus ModbusLink::write(int unit, std::uint16_t address, int count, const std::uint16_t* src,
                             std::string_view what, TimeNs deadline_ns) {
  // libmodbus takes const data for writes; the cast only unifies the internal signature.
  return transact(Op::kWrite, unit, address, count, const_cast<std::uint16_t*>(src), what,
                  deadline_ns);
}

LinkStatus ModbusLink::transact(Op op, int unit, std::uint16_t address, int count,
                                std::uint16_t* data, std::string_view what, TimeNs deadline_ns) {
  const char* verb = op == Op::kWrite ? "write " : "read ";
  auto context = [&]() {
    return std::string(verb) + std::string(what) + " " + format_address(address, count) +
           " (unit " + std::to_string(unit) + ", " + options_.describe() + ")";
  };
  const int max_count = op == Op::kWrite ? MODBUS_MAX_WRITE_REGISTERS : MODBUS_MAX_READ_REGISTERS;
  if (count < 1 || count > max_count || unit < 0 || unit > kMaxUnitId ||
      static_cast<int>(address) + count - 1 > 0xFFFF) {
    return {ErrorKind::kBadReply, 0, context() + ": invalid request (count or unit out of range)"};
  }
  std::lock_guard lock(mutex_);
  ++counters_.transactions;
  const TimeNs start_ns = steady_now_ns();
  auto failed = [&](LinkStatus status) {
    ++counters_.failures;
    return status;
  };
  if (!connected_) {
    LinkStatus status = connect_locked(start_ns, deadline_ns);
    if (!status.ok()) {
      status.message = context() + ": " + status.message;
      return failed(std::move(status));
    }
  }
  if (flush_pending_) {
    modbus_flush(ctx_);
    flush_pending_ = false;
  }
  const TimeNs now_ns = steady_now_ns();
  if (!set_timeouts_locked(deadline_ns - now_ns)) {
    return failed({ErrorKind::kDeadline, 0, context() + ": no time left before the deadline"});
  }
  modbus_set_slave(ctx_, unit);
  int rc = -1;
  switch (op) {
    case Op::kRead:
      rc = modbus_read_registers(ctx_, address, count, data);
      break;
    case Op::kReadInput:
      rc = modbus_read_input_registers(ctx_, address, count, data);
      break;
    case Op::kWrite:
      rc = count == 1 ? modbus_write_register(ctx_, address, data[0])
                      : modbus_write_registers(ctx_, address, count, data);
      break;
  }
  const int err = errno;
  const TimeNs end_ns = steady_now_ns();
  if (rc == count) {
    backoff_s_ = 0.0;
    return {};
  }
  LinkStatus status;
  if (rc >= 0) {
    status = {ErrorKind::kBadReply, 0,
              context() + ": reply carries " + std::to_string(rc) + " register(s), expected " +
                  std::to_string(count)};
  } else if (err == ETIMEDOUT) {
    status = {ErrorKind::kTimeout, 0,
              context() + ": no reply within " + format_ms(end_ns - now_ns)};
  } else if (err >= EMBXILFUN && err <= EMBXGTAR) {
    const int code = err - MODBUS_ENOBASE;
    char buf[16];
    std::snprintf(buf, sizeof(buf), "0x%02X", code);
    status = {ErrorKind::kException, code,
              context() + ": exception " + buf + " (" + exception_name(code) + ")"};
  } else if (is_bad_reply_errno(err)) {
    status = {ErrorKind::kBadReply, 0, context() + ": bad reply: " + modbus_strerror(err)};
  } else {
    status = {ErrorKind::kLinkDown, 0, context() + ": link lost: " + modbus_strerror(err)};
  }
  switch (status.kind) {
    case ErrorKind::kTimeout:
      ++counters_.timeouts;
      break;
    case ErrorKind::kException:
      ++counters_.exceptions;
      break;
    case ErrorKind::kBadReply:
      ++counters_.bad_replies;
      break;
    default:
      break;
  }
  if (status.kind == ErrorKind::kLinkDown) {
    drop_link_locked(end_ns);
  } else if (status.kind == ErrorKind::kTimeout || status.kind == ErrorKind::kBadReply) {
    // The stream may now hold a late or partial reply. TCP: start a fresh connection (libmodbus
    // would otherwise pair the next request with the stale reply). RTU: flush before the next one.
    if (options_.transport == Transport::kTcp) {
      drop_link_locked(end_ns);
    } else {
      flush_pending_ = true;
    }
  }
  return failed(std::move(status));
}

}  // namespace ptz::drivers::modbus
