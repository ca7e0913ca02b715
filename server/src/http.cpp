// HTTP/1.1 front end on Boost.Beast: asynchronous, so long-lived event streams and long-polls
// hold no thread; request handling is delegated to the Service.
#include "hatp/server/http.hpp"

#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <algorithm>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <deque>
#include <limits>
#include <optional>

#include "embedded_web.hpp"

namespace hatp::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;
using nlohmann::json;

namespace {

std::string urlDecode(std::string_view s) {
  std::string out;
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size() && std::isxdigit(static_cast<unsigned char>(s[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(s[i + 2]))) {
      out += static_cast<char>(std::stoi(std::string(s.substr(i + 1, 2)), nullptr, 16));
      i += 2;
    } else if (s[i] == '+') {
      out += ' ';
    } else {
      out += s[i];
    }
  }
  return out;
}

void splitTarget(std::string_view target, std::string& path,
                 std::map<std::string, std::string>& query) {
  size_t q = target.find('?');
  path = urlDecode(target.substr(0, q));
  if (q == std::string_view::npos) return;
  std::string_view rest = target.substr(q + 1);
  while (!rest.empty()) {
    size_t amp = rest.find('&');
    std::string_view kv = rest.substr(0, amp);
    size_t eq = kv.find('=');
    query[urlDecode(kv.substr(0, eq))] =
        eq == std::string_view::npos ? "" : urlDecode(kv.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    rest = rest.substr(amp + 1);
  }
}

std::string errorBody(const std::string& code, const std::string& message,
                      json details = json::object()) {
  return json{{"error", {{"code", code}, {"message", message}, {"details", details}}}}.dump();
}

// A resumption point from a client: decimal digits only, at most 2^63 - 1 (the largest id a
// session's event log can reach). std::stoull would take "12abc" as 12 and "-1" as 2^64 - 1.
std::optional<uint64_t> parseEventId(std::string_view text) {
  size_t i = 0;
  while (i + 1 < text.size() && text[i] == '0') ++i;
  text.remove_prefix(i);
  if (text.empty() || text.size() > 19) return std::nullopt;
  uint64_t value = 0;
  for (char c : text) {
    if (c < '0' || c > '9') return std::nullopt;
    value = value * 10 + static_cast<uint64_t>(c - '0');  // 19 digits fit in 64 bits
  }
  if (value > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) return std::nullopt;
  return value;
}

// A client's text quoted in an error message: printable ASCII (the JSON must stay valid
// UTF-8), at most 40 characters.
std::string quoteClientText(std::string_view text) {
  std::string out = "'";
  for (size_t i = 0; i < text.size() && i < 40; ++i)
    out += text[i] >= 0x20 && text[i] < 0x7f ? text[i] : '?';
  return out + (text.size() > 40 ? "...'" : "'");
}

// Connections beyond the limit being answered 503 at once, at most; beyond these, a connection
// is closed without an answer.
constexpr size_t kRefusalSlots = 64;
// How long an answered connection that is to be closed keeps reading (and discarding) what
// the client still sends, so that closing with unread input does not reset the connection
// before the client has read the answer.
constexpr auto kLinger = std::chrono::seconds(2);
constexpr auto kRefusalLinger = std::chrono::milliseconds(500);

// A body's share of HttpConfig::maxBodyMemoryBytes, from its headers until its answer.
class BodyReservation {
 public:
  // Null when the budget has no room for `bytes`.
  static std::shared_ptr<BodyReservation> take(const std::shared_ptr<ConnectionCounts>& counts,
                                               size_t bytes, size_t budget) {
    size_t used = counts->bodyBytes.load();
    do {
      if (used + bytes > budget) return nullptr;
    } while (!counts->bodyBytes.compare_exchange_weak(used, used + bytes));
    return std::shared_ptr<BodyReservation>(new BodyReservation(counts, bytes));
  }
  ~BodyReservation() { counts_->bodyBytes -= bytes_; }
  BodyReservation(const BodyReservation&) = delete;
  BodyReservation& operator=(const BodyReservation&) = delete;

 private:
  BodyReservation(std::shared_ptr<ConnectionCounts> counts, size_t bytes)
      : counts_(std::move(counts)), bytes_(bytes) {}
  std::shared_ptr<ConnectionCounts> counts_;
  size_t bytes_;
};

class Connection : public std::enable_shared_from_this<Connection> {
 public:
  enum class Role { serve, refuse };
  Connection(tcp::socket socket, Service& service, const HttpConfig& config,
             std::shared_ptr<ConnectionCounts> counts, Role role)
      : stream_(std::move(socket)),
        service_(service),
        config_(config),
        counts_(std::move(counts)),
        role_(role),
        heartbeat_(stream_.get_executor()) {}

  ~Connection() {
    if (role_ == Role::serve)
      --counts_->open;
    else
      --counts_->refused;
  }

  void start() {
    if (role_ == Role::refuse) {
      return asio::dispatch(stream_.get_executor(), [self = shared_from_this()] {
        self->sendRaw(503,
                      errorBody("too_many_connections",
                                "the server has " + std::to_string(self->config_.maxConnections) +
                                    " connections open; try again later",
                                {{"max_connections", self->config_.maxConnections}}),
                      {{"Retry-After", "1"}});
      });
    }
    asio::dispatch(stream_.get_executor(),
                   beast::bind_front_handler(&Connection::read, shared_from_this()));
  }

 private:
  // A request is read in phases, each with its own deadline: waiting for its first byte (the
  // keep-alive idle timeout), its headers (the header timeout, which for a connection's first
  // request runs from the accept: a client that trickles bytes or sends nothing is closed),
  // then its body (the body timeout).
  void read() {
    // Beast reads at most the buffer's free capacity (at least 512 bytes) per system call; a
    // request with a body gets kReadChunk (a plan request of 11 KB took some 25 reads in 512
    // byte steps), an idle or slow connection holds only kHeaderChunk.
    if (buffer_.capacity() < kHeaderChunk) buffer_.reserve(kHeaderChunk);
    parser_.emplace();
    parser_->body_limit(config_.maxBodyBytes);
    parser_->header_limit(64 * 1024);
    if (!served_ || buffer_.size() > 0) return readHeader();  // first or pipelined request
    stream_.expires_after(std::chrono::seconds(config_.idleTimeoutS));
    stream_.async_read_some(buffer_.prepare(buffer_.capacity()),
                            [self = shared_from_this()](beast::error_code ec, size_t n) {
                              if (ec) return self->close();
                              self->buffer_.commit(n);
                              self->readHeader();
                            });
  }

  void readHeader() {
    stream_.expires_after(std::chrono::seconds(config_.headerTimeoutS));
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&Connection::onHeader, shared_from_this()));
  }

  void onHeader(beast::error_code ec, size_t) {
    if (ec) return onReadError(ec);
    if (parser_->is_done()) return onRead();
    // Many large bodies at once would hold their sum in memory (and more while parsed): the
    // budget refuses one before reading it.
    const size_t bodyBytes = parser_->content_length().value_or(config_.maxBodyBytes);
    reservation_ = BodyReservation::take(counts_, bodyBytes, config_.maxBodyMemoryBytes);
    if (!reservation_)
      return sendRaw(503,
                     errorBody("server_busy", "request bodies being handled fill the " +
                                                  std::to_string(config_.maxBodyMemoryBytes) +
                                                  " bytes allowed; try again later"),
                     {{"Retry-After", "1"}});
    if (buffer_.capacity() < kReadChunk) buffer_.reserve(kReadChunk);
    stream_.expires_after(std::chrono::seconds(config_.bodyTimeoutS));
    auto& msg = parser_->get();
    if (auto it = msg.find(http::field::expect);
        it != msg.end() && beast::iequals(it->value(), "100-continue")) {
      // curl, for one, waits a second for this before it sends a large body.
      static const std::string kContinue = "HTTP/1.1 100 Continue\r\n\r\n";
      return asio::async_write(stream_, asio::buffer(kContinue),
                               [self = shared_from_this()](beast::error_code ec, size_t) {
                                 if (ec) return self->close();
                                 self->readBody();
                               });
    }
    readBody();
  }

  void readBody() {
    http::async_read(stream_, buffer_, *parser_,
                     [self = shared_from_this()](beast::error_code ec, size_t) {
                       if (ec) return self->onReadError(ec);
                       self->onRead();
                     });
  }

  void onReadError(beast::error_code ec) {
    reservation_.reset();
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::connection_reset || ec == asio::error::eof ||
        ec == asio::error::operation_aborted) {
      return close();
    }
    // Refused on its length alone (Content-Length) or once the limit is passed (chunked): the
    // rest of the body is discarded, never held.
    if (ec == http::error::body_limit) {
      return sendRaw(413,
                     errorBody("too_large", "request body exceeds " +
                                                std::to_string(config_.maxBodyBytes) + " bytes"));
    }
    sendRaw(400, errorBody("bad_http", ec.message()));
  }

  void onRead() {
    served_ = true;
    auto reservation = std::move(reservation_);
    auto& msg = parser_->get();
    Request req;
    req.method = std::string(msg.method_string());
    splitTarget(std::string_view(msg.target().data(), msg.target().size()), req.path, req.query);
    req.body = std::move(msg.body());
    if (auto it = msg.find(http::field::authorization); it != msg.end())
      req.authorization = std::string(it->value());
    if (auto it = msg.find("Last-Event-ID"); it != msg.end())
      req.lastEventId = std::string(it->value());
    keepAlive_ = msg.keep_alive();
    if (req.method == "GET" && req.path.rfind("/v1", 0) != 0) return sendStatic(req.path);
    if (req.method == "GET" && isEventsRoute(req.path)) return startEvents(req);
    auto self = shared_from_this();
    started_ = std::chrono::steady_clock::now();
    // The body's reservation lasts until the answer: the handler parses and holds it.
    service_.handle(req, [self, method = req.method, path = req.path,
                          reservation = std::move(reservation)](Response r) {
      asio::dispatch(self->stream_.get_executor(),
                     [self, r = std::move(r), method, path]() mutable {
                       self->send(std::move(r), method, path);
                     });
    });
  }

  static bool isEventsRoute(const std::string& path) {
    return path.rfind("/v1/sessions/", 0) == 0 && path.size() > 20 &&
           path.compare(path.size() - 7, 7, "/events") == 0;
  }

  void send(Response r, const std::string& method, const std::string& path) {
    double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started_)
            .count();
    if (config_.logRequests) spdlog::info("http {} {} {} {:.2f}ms", method, path, r.status, ms);
    auto res = std::make_shared<http::response<http::string_body>>(
        static_cast<http::status>(r.status), 11);
    res->set(http::field::server, "hatpd");
    res->set(http::field::content_type, "application/json");
    for (auto& [k, v] : r.headers) res->set(k, v);
    res->keep_alive(keepAlive_);
    res->body() = r.raw ? *r.raw : r.body.dump();
    res->prepare_payload();
    stream_.expires_after(std::chrono::seconds(config_.idleTimeoutS));
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, size_t) {
                        if (ec || !self->keepAlive_) return self->close();
                        self->read();
                      });
  }

  // An error answer after which the connection is closed.
  void sendRaw(int status, std::string body,
               std::vector<std::pair<std::string, std::string>> headers = {}) {
    auto res =
        std::make_shared<http::response<http::string_body>>(static_cast<http::status>(status), 11);
    res->set(http::field::server, "hatpd");
    res->set(http::field::content_type, "application/json");
    for (auto& [k, v] : headers) res->set(k, v);
    res->keep_alive(false);
    res->body() = std::move(body);
    res->prepare_payload();
    stream_.expires_after(kLinger);
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, size_t) {
                        if (ec) return self->close();
                        self->lingeringClose();
                      });
  }

  // Closing a socket with unread input makes the kernel reset the connection, which can
  // destroy the answer before the client has read it (a client still sending a refused body
  // would see only "connection reset"). So: end our side, read and discard until the client
  // closes or the linger time is over, then close.
  void lingeringClose() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    if (ec) return close();
    buffer_.clear();
    stream_.expires_after(role_ == Role::refuse ? kRefusalLinger : kLinger);
    discard();
  }

  void discard() {
    stream_.async_read_some(buffer_.prepare(std::max(buffer_.capacity(), kHeaderChunk)),
                            [self = shared_from_this()](beast::error_code ec, size_t) {
                              if (ec) return self->close();
                              self->discard();
                            });
  }

  // The web page (server/web/ and clients/js, embedded at build time). Public like
  // /v1/health: it holds no data; the page reads the API with the user's token.
  void sendStatic(const std::string& path) {
    const auto& files = embeddedWeb();
    auto it = files.find(path == "/" ? "/index.html" : path);
    if (it == files.end()) {
      started_ = std::chrono::steady_clock::now();
      Response r;
      r.status = 404;
      r.body = json::parse(errorBody("not_found", "no page " + path));
      return send(std::move(r), "GET", path);
    }
    if (config_.logRequests) spdlog::info("http GET {} 200 (page)", path);
    auto res = std::make_shared<http::response<http::string_body>>(http::status::ok, 11);
    res->set(http::field::server, "hatpd");
    res->set(http::field::content_type, it->second.first);
    res->set(http::field::cache_control, "no-cache");
    res->set("X-Content-Type-Options", "nosniff");
    res->set("Content-Security-Policy", "default-src 'self'");
    res->keep_alive(keepAlive_);
    res->body() = it->second.second;
    res->prepare_payload();
    stream_.expires_after(std::chrono::seconds(config_.idleTimeoutS));
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, size_t) {
                        if (ec || !self->keepAlive_) return self->close();
                        self->read();
                      });
  }

  // ---- server-sent events ----
  void startEvents(const Request& req) {
    if (!service_.authorized(req))
      return sendRaw(401, errorBody("unauthorized", "missing or wrong bearer token"));
    std::string id = req.path.substr(13, req.path.size() - 13 - 7);
    log_ = service_.events(id);
    if (!log_) return sendRaw(404, errorBody("not_found", "no session " + id));
    uint64_t after = 0;
    if (!req.lastEventId.empty()) {
      auto id = parseEventId(req.lastEventId);
      if (!id)
        return sendRaw(400, errorBody("invalid_header",
                                      "Last-Event-ID must be an event id from 0 to " +
                                          std::to_string(std::numeric_limits<int64_t>::max()) +
                                          ", got " + quoteClientText(req.lastEventId),
                                      {{"path", "Last-Event-ID"}}));
      after = *id;
    } else if (auto it = req.query.find("last_event_id"); it != req.query.end()) {
      auto id = parseEventId(it->second);
      if (!id)
        return sendRaw(400, errorBody("invalid_query",
                                      "last_event_id must be an event id from 0 to " +
                                          std::to_string(std::numeric_limits<int64_t>::max()) +
                                          ", got " + quoteClientText(it->second),
                                      {{"path", "?last_event_id"}}));
      after = *id;
    }
    stream_.expires_never();
    std::string head =
        "HTTP/1.1 200 OK\r\nServer: hatpd\r\nContent-Type: text/event-stream\r\nCache-Control: "
        "no-cache\r\n"
        "Connection: keep-alive\r\nX-Accel-Buffering: no\r\n\r\n: connected\n\n";
    enqueue(std::make_shared<const std::string>(std::move(head)));
    std::vector<Event> backlog;
    std::weak_ptr<Connection> weak = shared_from_this();
    auto executor = stream_.get_executor();
    token_ = log_->subscribe(
        after,
        [weak, executor](const Event& e) {
          // Called on the publisher's thread: hand the event's frame (serialized once for
          // every stream) to this connection's strand.
          asio::post(executor, [weak, frame = e.sse, closing = e.type == "closed"] {
            if (auto self = weak.lock()) self->deliver(frame, closing);
          });
        },
        backlog);
    for (const auto& e : backlog) deliver(e.sse, e.type == "closed");
    scheduleHeartbeat();
    // Detect the client going away: a read completes with an error.
    auto probe = std::make_shared<std::array<char, 1>>();
    stream_.async_read_some(
        asio::buffer(*probe),
        [self = shared_from_this(), probe](beast::error_code, size_t) { self->close(); });
  }

  void deliver(std::shared_ptr<const std::string> frame, bool closing) {
    if (closed_) return;
    enqueue(std::move(frame));
    if (closing) closeAfterWrites_ = true;
  }

  void scheduleHeartbeat() {
    heartbeat_.expires_after(std::chrono::milliseconds(config_.heartbeatMs));
    heartbeat_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (ec || self->closed_) return;
      static const auto beat = std::make_shared<const std::string>(": heartbeat\n\n");
      self->enqueue(beat);
      self->scheduleHeartbeat();
    });
  }

  void enqueue(std::shared_ptr<const std::string> chunk) {
    if (closed_) return;
    if (outbox_.size() > 10000) return close();  // a client that does not read is dropped
    outbox_.push_back(std::move(chunk));
    if (!writing_) writeNext();
  }

  // Writes everything queued so far in one gathered write: a burst of events costs one
  // system call per stream, not one per event.
  void writeNext() {
    writing_ = true;
    size_t n = std::min<size_t>(outbox_.size(), 64);
    std::vector<asio::const_buffer> buffers;
    buffers.reserve(n);
    for (size_t i = 0; i < n; ++i) buffers.push_back(asio::buffer(*outbox_[i]));
    asio::async_write(stream_.socket(), buffers,
                      [self = shared_from_this(), n](beast::error_code ec, size_t) {
                        self->writing_ = false;
                        if (ec) return self->close();
                        for (size_t i = 0; i < n; ++i) self->outbox_.pop_front();
                        if (!self->outbox_.empty()) return self->writeNext();
                        if (self->closeAfterWrites_) self->close();
                      });
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    if (log_ && token_) log_->unsubscribe(token_);
    heartbeat_.cancel();
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.socket().close(ec);
  }

  static constexpr size_t kReadChunk = 64 * 1024;
  static constexpr size_t kHeaderChunk = 4 * 1024;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  Service& service_;
  const HttpConfig& config_;
  std::shared_ptr<ConnectionCounts> counts_;
  std::shared_ptr<BodyReservation> reservation_;  // the body being read
  Role role_;
  bool served_ = false;  // a request was read: later ones wait with the idle timeout
  bool keepAlive_ = true;
  std::chrono::steady_clock::time_point started_;
  // Event stream.
  std::shared_ptr<EventLog> log_;
  uint64_t token_ = 0;
  asio::steady_timer heartbeat_;
  std::deque<std::shared_ptr<const std::string>> outbox_;
  bool writing_ = false;
  bool closed_ = false, closeAfterWrites_ = false;
};

std::optional<size_t> descriptorLimit() {
  rlimit limit{};
  if (getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return std::nullopt;
  return static_cast<size_t>(limit.rlim_cur);
}

}  // namespace

size_t defaultMaxConnections() {
  constexpr size_t kMost = 16384;
  auto soft = descriptorLimit();
  if (!soft) return kMost;
  // Idle, hatpd holds about 20 descriptors (SQLite's files, epoll, timers, logs; DDS adds a
  // dozen); the rest of the reserve is for refusing connections beyond the limit.
  size_t reserve = std::min<size_t>(*soft / 2, 64 + kRefusalSlots);
  return std::clamp<size_t>(*soft - reserve, 1, kMost);
}

HttpServer::HttpServer(asio::io_context& io, Service& service, HttpConfig config)
    : io_(io),
      service_(service),
      config_(std::move(config)),
      acceptor_(asio::make_strand(io)),
      acceptRetry_(acceptor_.get_executor()) {
  if (config_.maxConnections == 0) config_.maxConnections = defaultMaxConnections();
  // Refusals take half of what the limit leaves of the descriptors, the rest is for hatpd's
  // own files: answering them must not itself run out (64 refusals of 64 connections at
  // ulimit -n 128 did).
  auto soft = descriptorLimit();
  refusalSlots_ =
      soft ? std::min(kRefusalSlots, (*soft - std::min(*soft, config_.maxConnections)) / 2)
           : kRefusalSlots;
}

uint16_t HttpServer::listen() {
  beast::error_code ec;
  auto address = asio::ip::make_address(config_.host, ec);
  if (ec) throw std::runtime_error("invalid listen address '" + config_.host + "'");
  tcp::endpoint endpoint(address, config_.port);
  acceptor_.open(endpoint.protocol());
  acceptor_.set_option(asio::socket_base::reuse_address(true));
  acceptor_.bind(endpoint, ec);
  if (ec)
    throw std::runtime_error("cannot listen on " + config_.host + ":" +
                             std::to_string(config_.port) + ": " + ec.message());
  acceptor_.listen(asio::socket_base::max_listen_connections);
  accept();
  return acceptor_.local_endpoint().port();
}

void HttpServer::stop() {
  beast::error_code ec;
  acceptor_.close(ec);  // the pending accept or back-off ends with an error and is not renewed
}

void HttpServer::accept() {
  acceptor_.async_accept(asio::make_strand(io_), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted || !acceptor_.is_open()) return;
    if (ec && ec != asio::error::connection_aborted) return backOff(ec);
    if (acceptDelayMs_ > 0) {
      spdlog::info("accept: accepting again ({} connections open)", counts_->open.load());
      acceptDelayMs_ = 0;
    }
    if (!ec) admit(std::move(socket));
    accept();
  });
}

// Out of descriptors (EMFILE, ENFILE) or memory, accept fails at once and would fail again
// at once: retrying in a loop spun a core while the pending clients waited anyway. They
// stay in the listen backlog and are taken a few milliseconds after descriptors free up.
void HttpServer::backOff(const boost::system::error_code& ec) {
  if (acceptDelayMs_ == 0)
    spdlog::warn(
        "accept: {} ({} connections open, --max-connections {}); retrying every {} ms at most "
        "until it succeeds (raise ulimit -n or lower --max-connections)",
        ec.message(), counts_->open.load(), config_.maxConnections, kMaxAcceptDelayMs);
  acceptDelayMs_ = std::clamp(acceptDelayMs_ * 2, 5, kMaxAcceptDelayMs);
  acceptRetry_.expires_after(std::chrono::milliseconds(acceptDelayMs_));
  acceptRetry_.async_wait([this](beast::error_code ec) {
    if (!ec && acceptor_.is_open()) accept();
  });
}

void HttpServer::admit(tcp::socket socket) {
  beast::error_code ec;
  socket.set_option(tcp::no_delay(true), ec);
  auto role = Connection::Role::serve;
  if (counts_->open.load() < config_.maxConnections) {
    ++counts_->open;
  } else if (counts_->refused.load() < refusalSlots_) {
    ++counts_->refused;
    role = Connection::Role::refuse;
    auto now = std::chrono::steady_clock::now();
    ++refusedSinceLog_;
    if (now - lastRefusalLog_ > std::chrono::seconds(10)) {
      spdlog::warn("refused {} connection(s) with 503: {} open (--max-connections)",
                   refusedSinceLog_, config_.maxConnections);
      lastRefusalLog_ = now;
      refusedSinceLog_ = 0;
    }
  } else {
    return;  // closed unanswered: the refusals in progress hold descriptors enough
  }
  std::make_shared<Connection>(std::move(socket), service_, config_, counts_, role)->start();
}

}  // namespace hatp::server
