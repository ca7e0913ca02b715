#pragma once
#include <atomic>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/steady_timer.hpp>
#include <chrono>
#include <memory>
#include <string>

#include "hatp/server/service.hpp"

namespace hatp::server {

struct HttpConfig {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0: an ephemeral port
  size_t maxBodyBytes = 8 * 1024 * 1024;
  // All request bodies being received or handled at once (a chunked body counts as
  // maxBodyBytes until it is read); a body beyond it is answered 503 before it is read.
  size_t maxBodyMemoryBytes = 256 * 1024 * 1024;
  int heartbeatMs = 15000;  // event-stream heartbeat
  int idleTimeoutS = 120;   // between requests of a keep-alive connection; and each answer's write
  int headerTimeoutS = 10;  // from accepting (or a request's first byte) to the end of its headers
  int bodyTimeoutS = 60;    // from the end of the headers to the end of the body
  size_t maxConnections = 0;  // open at once, event streams included; 0: defaultMaxConnections()
  bool logRequests = false;
};

// What `ulimit -n` (RLIMIT_NOFILE) leaves for connections after the descriptors the rest of
// hatpd needs (SQLite, DDS, timers, the refusals of connections beyond the limit), at most
// 16384.
size_t defaultMaxConnections();

// Connections open now; shared with the connections, which may outlive the server.
struct ConnectionCounts {
  std::atomic<size_t> open{0};       // served
  std::atomic<size_t> refused{0};    // being answered 503 and closed
  std::atomic<size_t> bodyBytes{0};  // reserved by bodies being received or handled
};

class HttpServer {
 public:
  HttpServer(boost::asio::io_context& io, Service& service, HttpConfig config);
  // Binds and starts accepting; returns the bound port. Throws std::runtime_error.
  uint16_t listen();
  void stop();
  size_t maxConnections() const { return config_.maxConnections; }

 private:
  void accept();
  void admit(boost::asio::ip::tcp::socket socket);
  void backOff(const boost::system::error_code& ec);
  boost::asio::io_context& io_;
  Service& service_;
  HttpConfig config_;
  boost::asio::ip::tcp::acceptor acceptor_;
  static constexpr int kMaxAcceptDelayMs = 100;
  boost::asio::steady_timer acceptRetry_;  // on the acceptor's strand, as what follows
  int acceptDelayMs_ = 0;                  // > 0 while accept fails for lack of descriptors
  size_t refusalSlots_ = 0;                // refusals answered at once (beyond: closed unanswered)
  size_t refusedSinceLog_ = 0;
  std::chrono::steady_clock::time_point lastRefusalLog_{};
  std::shared_ptr<ConnectionCounts> counts_ = std::make_shared<ConnectionCounts>();
};

}  // namespace hatp::server
