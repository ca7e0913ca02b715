#pragma once
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <string>

#include "hatp/server/service.hpp"

namespace hatp::server {

struct HttpConfig {
  std::string host = "127.0.0.1";
  uint16_t port = 8080;  // 0: an ephemeral port
  size_t maxBodyBytes = 8 * 1024 * 1024;
  int heartbeatMs = 15000;  // event-stream heartbeat
  int idleTimeoutS = 120;   // idle keep-alive connections are closed
  bool logRequests = false;
};

class HttpServer {
 public:
  HttpServer(boost::asio::io_context& io, Service& service, HttpConfig config);
  // Binds and starts accepting; returns the bound port. Throws std::runtime_error.
  uint16_t listen();
  void stop();

 private:
  void accept();
  boost::asio::io_context& io_;
  Service& service_;
  HttpConfig config_;
  boost::asio::ip::tcp::acceptor acceptor_;
};

}  // namespace hatp::server
