// Every call runs its own io_context with one coroutine, so that tcp_stream deadlines bound
// connect, write and read together (Beast's synchronous calls have no timeouts).
#include "hatp/client/client.hpp"

#include <boost/asio/co_spawn.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/redirect_error.hpp>
#include <boost/asio/use_awaitable.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

namespace hatp::client {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

Error::Error(int status, std::string code, std::string message, json details,
             std::optional<double> retryAfter)
    : std::runtime_error(std::to_string(status) + " " + code + ": " + message),
      status_(status),
      code_(std::move(code)),
      message_(std::move(message)),
      details_(std::move(details)),
      retryAfter_(retryAfter) {}

namespace {

std::string encode(const std::string& part) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  for (unsigned char ch : part) {
    if (std::isalnum(ch) || ch == '-' || ch == '_' || ch == '.' || ch == '~') {
      out += static_cast<char>(ch);
    } else {
      out += '%';
      out += hex[ch >> 4];
      out += hex[ch & 15];
    }
  }
  return out;
}

Error errorFrom(int status, const std::string& body, std::optional<double> retryAfter) {
  json parsed = json::parse(body, nullptr, false);
  if (!parsed.is_discarded() && parsed.is_object() && parsed.contains("error") &&
      parsed["error"].is_object()) {
    const json& e = parsed["error"];
    return Error(status, e.value("code", ""), e.value("message", ""),
                 e.value("details", json::object()), retryAfter);
  }
  return Error(status, "http_" + std::to_string(status), body.substr(0, 200), json::object(),
               retryAfter);
}

std::optional<double> retryAfterOf(const http::fields& fields) {
  auto it = fields.find(http::field::retry_after);
  if (it == fields.end()) return std::nullopt;
  try {
    return std::stod(std::string(it->value()));
  } catch (...) {
    return std::nullopt;
  }
}

struct Answer {
  int status = 0;
  std::string body;
  std::optional<double> retryAfter;
};

asio::awaitable<Answer> exchange(std::string host, std::string port,
                                 http::request<http::string_body> req, Millis timeout) {
  auto ex = co_await asio::this_coro::executor;
  tcp::resolver resolver(ex);
  beast::tcp_stream stream(ex);
  stream.expires_after(timeout);  // one deadline for the whole exchange
  auto endpoints = co_await resolver.async_resolve(host, port, asio::use_awaitable);
  co_await stream.async_connect(endpoints, asio::use_awaitable);
  co_await http::async_write(stream, req, asio::use_awaitable);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(std::numeric_limits<std::uint64_t>::max());
  co_await http::async_read(stream, buffer, parser, asio::use_awaitable);
  beast::error_code ec;
  stream.socket().shutdown(tcp::socket::shutdown_both, ec);
  auto& res = parser.get();
  co_return Answer{static_cast<int>(res.result_int()), std::move(res.body()),
                   retryAfterOf(res.base())};
}

// Splits the text of a server-sent event stream into events.
class SseParser {
 public:
  template <class Emit>
  void push(const char* data, size_t n, Emit&& emit) {
    buffer_.append(data, n);
    size_t start = 0;
    for (;;) {
      size_t nl = buffer_.find_first_of("\r\n", start);
      if (nl == std::string::npos) break;
      size_t next = nl + 1;
      if (buffer_[nl] == '\r') {
        if (nl + 1 == buffer_.size()) break;  // may be half of "\r\n"
        if (buffer_[nl + 1] == '\n') next = nl + 2;
      }
      line(std::string_view(buffer_).substr(start, nl - start), emit);
      start = next;
    }
    buffer_.erase(0, start);
  }

 private:
  template <class Emit>
  void line(std::string_view text, Emit& emit) {
    if (text.empty()) {
      if (!data_.empty() || type_ != "message") {
        Event e;
        if (!id_.empty() && id_.find_first_not_of("0123456789") == std::string::npos)
          e.id = std::stoull(id_);
        e.type = type_;
        json parsed = json::parse(data_, nullptr, false);
        e.data = data_.empty() ? json() : parsed.is_discarded() ? json(data_) : std::move(parsed);
        emit(std::move(e));
      }
      id_.clear();
      type_ = "message";
      data_.clear();
      hasData_ = false;
      return;
    }
    if (text.front() == ':') return;  // comment: connected, heartbeat
    size_t colon = text.find(':');
    std::string_view field = text.substr(0, colon);
    std::string_view value = colon == std::string_view::npos ? "" : text.substr(colon + 1);
    if (!value.empty() && value.front() == ' ') value.remove_prefix(1);
    if (field == "id") {
      id_ = value;
    } else if (field == "event") {
      type_ = value;
    } else if (field == "data") {
      if (hasData_) data_ += '\n';
      data_ += value;
      hasData_ = true;
    }
  }

  std::string buffer_, id_, type_ = "message", data_;
  bool hasData_ = false;
};

}  // namespace

// ------------------------------------------------------------------ Client

Client::Client(const std::string& baseUrl, std::string token, Millis timeout)
    : token_(std::move(token)), timeout_(timeout) {
  const std::string scheme = "http://";
  if (baseUrl.rfind(scheme, 0) != 0)
    throw std::invalid_argument("base URL must be http://HOST[:PORT], got '" + baseUrl + "'");
  std::string rest = baseUrl.substr(scheme.size());
  while (!rest.empty() && rest.back() == '/') rest.pop_back();
  if (rest.find('/') != std::string::npos)
    throw std::invalid_argument("base URL must have no path, got '" + baseUrl + "'");
  size_t colon = rest.rfind(':');
  host_ = colon == std::string::npos ? rest : rest.substr(0, colon);
  port_ = colon == std::string::npos ? "80" : rest.substr(colon + 1);
  if (host_.empty() || port_.empty() || port_.find_first_not_of("0123456789") != std::string::npos)
    throw std::invalid_argument("base URL must be http://HOST[:PORT], got '" + baseUrl + "'");
}

json Client::request(const std::string& method, const std::string& target,
                     const std::optional<json>& body, std::optional<Millis> timeout) const {
  http::request<http::string_body> req(http::string_to_verb(method), target, 11);
  if (req.method() == http::verb::unknown)
    throw std::invalid_argument("unknown HTTP method '" + method + "'");
  req.set(http::field::host, host_ + ":" + port_);
  req.set(http::field::accept, "application/json");
  req.set(http::field::user_agent, "hatp-client-cpp");
  if (!token_.empty()) req.set(http::field::authorization, "Bearer " + token_);
  if (body) {
    req.set(http::field::content_type, "application/json");
    req.body() = body->dump();
  }
  req.keep_alive(false);
  req.prepare_payload();

  asio::io_context io;
  Answer answer;
  std::exception_ptr failure;
  asio::co_spawn(io, exchange(host_, port_, std::move(req), timeout.value_or(timeout_)),
                 [&](std::exception_ptr e, Answer a) {
                   failure = e;
                   answer = std::move(a);
                 });
  io.run();
  if (failure) {
    try {
      std::rethrow_exception(failure);
    } catch (const boost::system::system_error& e) {
      std::string what = e.code() == beast::error::timeout ? "timed out" : e.what();
      throw TransportError(method + " " + target + ": " + what);
    }
  }
  if (answer.status >= 400) throw errorFrom(answer.status, answer.body, answer.retryAfter);
  if (answer.body.empty()) return json();
  json parsed = json::parse(answer.body, nullptr, false);
  if (parsed.is_discarded())
    throw TransportError(method + " " + target + ": the answer is not JSON");
  return parsed;
}

json Client::health() const {
  return request("GET", "/v1/health");
}
json Client::version() const {
  return request("GET", "/v1/version");
}

json Client::createDomain(const std::string& source, const std::optional<std::string>& name) const {
  json body = {{"source", source}};
  if (name) body["name"] = *name;
  return request("POST", "/v1/domains", body);
}
json Client::listDomains() const {
  return request("GET", "/v1/domains").at("domains");
}
json Client::getDomain(const std::string& id) const {
  return request("GET", "/v1/domains/" + encode(id));
}
json Client::deleteDomain(const std::string& id) const {
  return request("DELETE", "/v1/domains/" + encode(id));
}

json Client::createSession(const json& body) const {
  return request("POST", "/v1/sessions", body);
}
json Client::listSessions() const {
  return request("GET", "/v1/sessions").at("sessions");
}
json Client::findSession(const std::string& name) const {
  for (const auto& s : listSessions())
    if (s.value("name", "") == name) return s;
  throw Error(404, "not_found", "no session named '" + name + "'", json::object());
}
json Client::getSession(const std::string& id) const {
  return request("GET", "/v1/sessions/" + encode(id));
}
json Client::deleteSession(const std::string& id) const {
  return request("DELETE", "/v1/sessions/" + encode(id));
}
json Client::getBeliefs(const std::string& id, const std::string& agent) const {
  return request("GET", "/v1/sessions/" + encode(id) + "/beliefs/" + encode(agent));
}
json Client::getDivergences(const std::string& id) const {
  return request("GET", "/v1/sessions/" + encode(id) + "/divergences").at("divergences");
}
json Client::postUpdate(const std::string& id, const json& update) const {
  return request("POST", "/v1/sessions/" + encode(id) + "/updates", update);
}

json Client::requestPlan(const std::string& sessionId, const std::string& goal,
                         const json& options) const {
  json body = {{"goal", goal}};
  if (!options.empty()) body["options"] = options;
  return request("POST", "/v1/sessions/" + encode(sessionId) + "/plans", body);
}
json Client::getPlan(const std::string& id, std::optional<Millis> wait) const {
  if (!wait) return request("GET", "/v1/plans/" + encode(id));
  return request("GET", "/v1/plans/" + encode(id) + "?wait_ms=" + std::to_string(wait->count()),
                 std::nullopt, timeout_ + *wait);
}
json Client::waitPlan(const std::string& id, Millis timeout) const {
  auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    auto left = std::chrono::duration_cast<Millis>(deadline - std::chrono::steady_clock::now());
    json job = getPlan(id, std::clamp(left, Millis(0), Millis(60000)));
    std::string status = job.value("status", "");
    if (status == "succeeded" || status == "failed" || status == "cancelled") return job;
    if (std::chrono::steady_clock::now() >= deadline)
      throw TransportError("plan " + id + " still " + status + " after " +
                           std::to_string(timeout.count()) + " ms");
  }
}
json Client::cancelPlan(const std::string& id) const {
  return request("DELETE", "/v1/plans/" + encode(id));
}
json Client::plan(const json& req) const {
  return request("POST", "/v1/plan", req, std::max(timeout_, Millis(130000)));
}

std::unique_ptr<EventStream> Client::events(const std::string& sessionId,
                                            EventStreamOptions options) const {
  return std::make_unique<EventStream>(*this, sessionId, options);
}

// ------------------------------------------------------------------ EventStream

struct EventStream::Impl {
  Client client;
  std::string sessionId;
  EventStreamOptions options;

  std::mutex mutex;
  std::condition_variable cv;
  std::deque<Event> queue;
  std::exception_ptr error;
  bool ended = false, stop = false, connected = false;
  std::optional<uint64_t> lastId;
  int connections = 0;

  asio::io_context io;
  beast::tcp_stream* current = nullptr;  // touched on the io thread only
  std::thread thread;

  Impl(const Client& c, std::string id, EventStreamOptions o)
      : client(c), sessionId(std::move(id)), options(o), lastId(o.lastEventId) {}

  void run() {
    Millis delay = options.retry;
    for (;;) {
      bool readSomething = false;
      io.restart();
      asio::co_spawn(io, readOnce(readSomething), [this](std::exception_ptr e) {
        if (!e) return;
        try {
          std::rethrow_exception(e);
        } catch (const Error&) {
          std::lock_guard lock(mutex);
          error = e;
          ended = true;
        } catch (...) {
          // dropped, refused, idle: reconnect
        }
      });
      io.run();
      std::unique_lock lock(mutex);
      if (stop || ended || !options.reconnect) {
        ended = true;
        cv.notify_all();
        return;
      }
      if (readSomething) delay = options.retry;
      cv.wait_for(lock, delay, [this] { return stop; });
      if (stop) {
        ended = true;
        cv.notify_all();
        return;
      }
      delay = std::min(delay * 2, Millis(10000));
    }
  }

  asio::awaitable<void> readOnce(bool& readSomething) {
    auto ex = co_await asio::this_coro::executor;
    tcp::resolver resolver(ex);
    beast::tcp_stream stream(ex);
    current = &stream;
    struct Reset {
      Impl* self;
      ~Reset() { self->current = nullptr; }
    } reset{this};
    {
      std::lock_guard lock(mutex);
      if (stop) co_return;
    }
    stream.expires_after(options.idleTimeout);
    auto endpoints =
        co_await resolver.async_resolve(client.host_, client.port_, asio::use_awaitable);
    co_await stream.async_connect(endpoints, asio::use_awaitable);
    http::request<http::empty_body> req(http::verb::get,
                                        "/v1/sessions/" + encode(sessionId) + "/events", 11);
    req.set(http::field::host, client.host_ + ":" + client.port_);
    req.set(http::field::accept, "text/event-stream");
    req.set(http::field::cache_control, "no-cache");
    if (!client.token_.empty()) req.set(http::field::authorization, "Bearer " + client.token_);
    {
      std::lock_guard lock(mutex);
      if (lastId) req.set("Last-Event-ID", std::to_string(*lastId));
    }
    co_await http::async_write(stream, req, asio::use_awaitable);

    beast::flat_buffer buffer;
    http::response_parser<http::buffer_body> parser;
    parser.body_limit(std::numeric_limits<std::uint64_t>::max());
    co_await http::async_read_header(stream, buffer, parser, asio::use_awaitable);
    const int status = static_cast<int>(parser.get().result_int());
    if (status == 200) {
      std::lock_guard lock(mutex);
      ++connections;
      connected = true;
      cv.notify_all();
    }
    std::string errorBody;
    SseParser sse;
    bool closed = false;
    char chunk[8192];
    while (!parser.is_done() && !closed) {
      parser.get().body().data = chunk;
      parser.get().body().size = sizeof chunk;
      stream.expires_after(options.idleTimeout);
      beast::error_code ec;
      co_await http::async_read_some(stream, buffer, parser,
                                     asio::redirect_error(asio::use_awaitable, ec));
      if (ec == http::error::need_buffer) ec = {};
      size_t n = sizeof chunk - parser.get().body().size;
      if (status != 200) {
        errorBody.append(chunk, n);
      } else if (n > 0) {
        readSomething = true;
        sse.push(chunk, n, [&](Event e) {
          std::lock_guard lock(mutex);
          if (e.id) lastId = e.id;
          if (e.type == "closed") {
            closed = true;
            ended = true;
          }
          queue.push_back(std::move(e));
          cv.notify_all();
        });
      }
      if (ec) break;
    }
    if (status != 200) throw errorFrom(status, errorBody, retryAfterOf(parser.get().base()));
    beast::error_code ignored;
    stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
  }
};

EventStream::EventStream(const Client& client, std::string sessionId, EventStreamOptions options)
    : impl_(std::make_unique<Impl>(client, std::move(sessionId), options)) {
  impl_->thread = std::thread([impl = impl_.get()] { impl->run(); });
}

EventStream::~EventStream() {
  close();
}

std::optional<Event> EventStream::next(Millis timeout) {
  std::unique_lock lock(impl_->mutex);
  impl_->cv.wait_for(lock, timeout, [&] { return !impl_->queue.empty() || impl_->ended; });
  if (!impl_->queue.empty()) {
    Event e = std::move(impl_->queue.front());
    impl_->queue.pop_front();
    return e;
  }
  if (impl_->error) {
    auto e = impl_->error;
    impl_->error = nullptr;  // thrown once; later calls see the end
    std::rethrow_exception(e);
  }
  return std::nullopt;
}

bool EventStream::waitConnected(Millis timeout) {
  std::unique_lock lock(impl_->mutex);
  return impl_->cv.wait_for(lock, timeout, [&] { return impl_->connected || impl_->ended; }) &&
         impl_->connected;
}

bool EventStream::ended() {
  std::lock_guard lock(impl_->mutex);
  return impl_->ended && impl_->queue.empty();
}

std::optional<uint64_t> EventStream::lastEventId() {
  std::lock_guard lock(impl_->mutex);
  return impl_->lastId;
}

int EventStream::connections() {
  std::lock_guard lock(impl_->mutex);
  return impl_->connections;
}

void EventStream::dropConnection() {
  asio::post(impl_->io, [impl = impl_.get()] {
    if (impl->current) impl->current->close();
  });
}

void EventStream::close() {
  if (!impl_ || !impl_->thread.joinable()) return;
  {
    std::lock_guard lock(impl_->mutex);
    impl_->stop = true;
    impl_->cv.notify_all();
  }
  dropConnection();
  impl_->thread.join();
}

}  // namespace hatp::client
