// HTTP/1.1 front end on Boost.Beast: asynchronous, so long-lived event streams and long-polls
// hold no thread; request handling is delegated to the Service.
#include "hatp/server/http.hpp"

#include <spdlog/spdlog.h>

#include <boost/asio/bind_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <deque>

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

class Connection : public std::enable_shared_from_this<Connection> {
 public:
  Connection(tcp::socket socket, Service& service, const HttpConfig& config)
      : stream_(std::move(socket)),
        service_(service),
        config_(config),
        heartbeat_(stream_.get_executor()) {}

  void start() {
    asio::dispatch(stream_.get_executor(),
                   beast::bind_front_handler(&Connection::read, shared_from_this()));
  }

 private:
  void read() {
    // Beast reads at most the buffer's free capacity (at least 512 bytes) per system call: a
    // plan request of 11 KB took some 25 reads, each with its timer and epoll round.
    if (buffer_.capacity() < kReadChunk) buffer_.reserve(kReadChunk);
    parser_.emplace();
    parser_->body_limit(config_.maxBodyBytes);
    parser_->header_limit(64 * 1024);
    stream_.expires_after(std::chrono::seconds(config_.idleTimeoutS));
    http::async_read(stream_, buffer_, *parser_,
                     beast::bind_front_handler(&Connection::onRead, shared_from_this()));
  }

  void onRead(beast::error_code ec, size_t) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout ||
        ec == asio::error::connection_reset || ec == asio::error::eof) {
      return close();
    }
    if (ec == http::error::body_limit) {
      return sendRaw(413,
                     errorBody("too_large", "request body exceeds " +
                                                std::to_string(config_.maxBodyBytes) + " bytes"),
                     false);
    }
    if (ec) return sendRaw(400, errorBody("bad_http", ec.message()), false);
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
    service_.handle(req, [self, method = req.method, path = req.path](Response r) {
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
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, size_t) {
                        if (ec || !self->keepAlive_) return self->close();
                        self->read();
                      });
  }

  void sendRaw(int status, std::string body, bool keep) {
    auto res =
        std::make_shared<http::response<http::string_body>>(static_cast<http::status>(status), 11);
    res->set(http::field::server, "hatpd");
    res->set(http::field::content_type, "application/json");
    res->keep_alive(keep);
    res->body() = std::move(body);
    res->prepare_payload();
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code, size_t) {
      self->close();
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
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, size_t) {
                        if (ec || !self->keepAlive_) return self->close();
                        self->read();
                      });
  }

  // ---- server-sent events ----
  void startEvents(const Request& req) {
    if (!service_.authorized(req))
      return sendRaw(401, errorBody("unauthorized", "missing or wrong bearer token"), false);
    std::string id = req.path.substr(13, req.path.size() - 13 - 7);
    log_ = service_.events(id);
    if (!log_) return sendRaw(404, errorBody("not_found", "no session " + id), false);
    uint64_t after = 0;
    std::string last =
        !req.lastEventId.empty()
            ? req.lastEventId
            : (req.query.count("last_event_id") ? req.query.at("last_event_id") : "");
    if (!last.empty()) {
      try {
        after = std::stoull(last);
      } catch (...) {
        return sendRaw(400,
                       errorBody("invalid_header", "Last-Event-ID must be a number",
                                 {{"path", "Last-Event-ID"}}),
                       false);
      }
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
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  Service& service_;
  const HttpConfig& config_;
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

}  // namespace

HttpServer::HttpServer(asio::io_context& io, Service& service, HttpConfig config)
    : io_(io), service_(service), config_(std::move(config)), acceptor_(asio::make_strand(io)) {}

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
  acceptor_.close(ec);
}

void HttpServer::accept() {
  acceptor_.async_accept(asio::make_strand(io_), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted) return;
    if (!ec) {
      socket.set_option(tcp::no_delay(true), ec);
      std::make_shared<Connection>(std::move(socket), service_, config_)->start();
    }
    accept();
  });
}

}  // namespace hatp::server
