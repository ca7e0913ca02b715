// libpq helpers (pg_connection.hpp).
#include "pg_connection.hpp"

#include <cstring>
#include <regex>

namespace hatp::server::pg {

std::string Result::text(int row, int col) const {
  const char* p = PQgetvalue(r_.get(), row, col);
  return std::string(p, static_cast<size_t>(PQgetlength(r_.get(), row, col)));
}

int64_t Result::integer(int row, int col) const {
  if (isNull(row, col)) return 0;
  return std::stoll(PQgetvalue(r_.get(), row, col));
}

std::string Result::bytes(int row, int col) const {
  size_t n = 0;
  unsigned char* p =
      PQunescapeBytea(reinterpret_cast<const unsigned char*>(PQgetvalue(r_.get(), row, col)), &n);
  if (!p) throw StoreError("cannot decode a bytea value: out of memory");
  std::string out(reinterpret_cast<const char*>(p), n);
  PQfreemem(p);
  return out;
}

int64_t Result::affected() const {
  const char* n = PQcmdTuples(r_.get());
  return n && *n ? std::stoll(n) : 0;
}

Connection::Connection(const std::string& conninfo, const std::vector<Statement>& statements)
    : conninfo_(conninfo), statements_(statements) {
  connect();
}

Connection::~Connection() {
  if (conn_) PQfinish(conn_);
}

void Connection::connect() {
  conn_ = PQconnectdb(conninfo_.c_str());
  if (!conn_) throw StoreError("postgresql: out of memory opening a connection");
  if (PQstatus(conn_) != CONNECTION_OK) {
    std::string msg = PQerrorMessage(conn_);
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    PQfinish(conn_);
    conn_ = nullptr;
    throw StoreError("postgresql: cannot connect to '" + redacted(conninfo_) + "': " + msg);
  }
  // Less chatter in the server's log: NOTICEs (e.g. "relation already exists") are expected.
  PQsetNoticeProcessor(
      conn_, [](void*, const char*) {}, nullptr);
  // JSON is stored as text; the client and the server agree on UTF-8 whatever the locale.
  if (PQsetClientEncoding(conn_, "UTF8") != 0)
    throw StoreError("postgresql: cannot set client encoding UTF8: " +
                     std::string(PQerrorMessage(conn_)));
  prepareAll();
}

void Connection::prepareAll() {
  for (const auto& st : statements_) {
    Result r(PQprepare(conn_, st.name, st.sql, 0, nullptr));
    if (PQresultStatus(r.get()) != PGRES_COMMAND_OK) fail("prepare", r.get());
  }
}

void Connection::reset() {
  if (conn_) PQfinish(conn_);
  conn_ = nullptr;
  connect();
}

void Connection::fail(const char* op, const PGresult* r) const {
  std::string msg = r ? PQresultErrorMessage(r) : "";
  if (msg.empty() && conn_) msg = PQerrorMessage(conn_);
  while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
  const char* state = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
  throw StoreError(std::string(op) + ": " + msg +
                   (state ? std::string(" (SQLSTATE ") + state + ")" : std::string()));
}

Result Connection::exec(const char* op, const std::string& sql) {
  Result r(PQexec(conn_, sql.c_str()));
  ExecStatusType s = PQresultStatus(r.get());
  if (s != PGRES_COMMAND_OK && s != PGRES_TUPLES_OK) fail(op, r.get());
  return r;
}

namespace {

// libpq's parameter arrays for one call.
struct Params {
  Params(const char* op, const std::vector<Param>& params) {
    values.reserve(params.size());
    for (const auto& p : params) {
      // A text parameter travels as a C string: a NUL byte would silently cut it short.
      if (!p.binary && p.data->find('\0') != std::string::npos)
        throw StoreError(std::string(op) + ": a text value holds a NUL byte");
      values.push_back(p.data->c_str());
      lengths.push_back(static_cast<int>(p.data->size()));
      formats.push_back(p.binary ? 1 : 0);
    }
  }
  int count() const { return static_cast<int>(values.size()); }
  std::vector<const char*> values;
  std::vector<int> lengths, formats;
};

}  // namespace

Result Connection::run(const char* op, const char* statement, const std::vector<Param>& params) {
  Params p(op, params);
  Result r(PQexecPrepared(conn_, statement, p.count(), p.values.data(), p.lengths.data(),
                          p.formats.data(), 0));
  ExecStatusType s = PQresultStatus(r.get());
  if (s != PGRES_COMMAND_OK && s != PGRES_TUPLES_OK) fail(op, r.get());
  return r;
}

std::vector<int64_t> Connection::runAll(const char* op, const char* statement,
                                        const std::vector<std::vector<Param>>& paramLists) {
  std::vector<Params> all;
  all.reserve(paramLists.size());
  for (const auto& params : paramLists) all.emplace_back(op, params);  // may throw: nothing sent
  if (PQenterPipelineMode(conn_) != 1) fail(op, nullptr);
  std::string error;
  auto sent = [&](int ok) {
    if (ok != 1 && error.empty()) error = PQerrorMessage(conn_);
  };
  for (const auto& p : all)
    sent(PQsendQueryPrepared(conn_, statement, p.count(), p.values.data(), p.lengths.data(),
                             p.formats.data(), 0));
  sent(PQpipelineSync(conn_));
  // One result (then a null) per statement, PGRES_PIPELINE_ABORTED for those after a failure,
  // and PGRES_PIPELINE_SYNC at the end. Every result is read, whatever failed.
  std::vector<int64_t> affected;
  for (;;) {
    Result r(PQgetResult(conn_));
    if (!r.get()) {
      if (PQstatus(conn_) != CONNECTION_OK) break;  // the connection broke: no sync will come
      continue;
    }
    ExecStatusType s = PQresultStatus(r.get());
    if (s == PGRES_PIPELINE_SYNC) break;
    if (s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK) {
      affected.push_back(r.affected());
    } else if (error.empty()) {
      const char* state = PQresultErrorField(r.get(), PG_DIAG_SQLSTATE);
      error = PQresultErrorMessage(r.get());
      if (state) error += std::string(" (SQLSTATE ") + state + ")";
    }
  }
  if (PQstatus(conn_) == CONNECTION_OK) PQexitPipelineMode(conn_);
  if (error.empty() && affected.size() != all.size())
    error = "the connection broke: " + std::string(PQerrorMessage(conn_));
  if (!error.empty()) {
    while (!error.empty() && (error.back() == '\n' || error.back() == ' ')) error.pop_back();
    throw StoreError(std::string(op) + ": " + error);
  }
  return affected;
}

Lease::~Lease() {
  if (pool_ && c_) pool_->giveBack(std::move(c_));
}

Pool::Pool(std::string conninfo, std::vector<Statement> statements, size_t size)
    : conninfo_(std::move(conninfo)), statements_(std::move(statements)), size_(size ? size : 1) {}

Lease Pool::borrow() {
  std::unique_lock lock(mu_);
  cv_.wait(lock, [&] { return !idle_.empty() || open_ < size_; });
  if (!idle_.empty()) {
    auto c = std::move(idle_.back());
    idle_.pop_back();
    lock.unlock();
    if (!c->healthy()) {
      try {
        c->reset();
      } catch (...) {
        // The connection stays counted as open: the next borrower tries to reset it again.
        giveBack(std::move(c));
        throw;
      }
    }
    return Lease(*this, std::move(c));
  }
  ++open_;
  lock.unlock();
  try {
    return Lease(*this, std::make_unique<Connection>(conninfo_, statements_));
  } catch (...) {
    std::lock_guard relock(mu_);
    --open_;
    cv_.notify_one();
    throw;
  }
}

void Pool::giveBack(std::unique_ptr<Connection> c) {
  {
    std::lock_guard lock(mu_);
    idle_.push_back(std::move(c));
  }
  cv_.notify_one();
}

Transaction::~Transaction() {
  if (done_) return;
  // A failed statement leaves the transaction aborted; ROLLBACK ends it. If even that fails,
  // the connection is broken and is reset before its next use.
  PQclear(PQexec(c_.raw(), "ROLLBACK"));
}

std::string redacted(const std::string& conninfo) {
  // URI form: scheme://user:password@host...; keyword form and URI parameters: password=...
  static const std::regex uriPassword(R"(^(postgres(?:ql)?://[^:@/]*):[^@/]*@)");
  static const std::regex keywordPassword(R"((password\s*=\s*)('[^']*'|[^\s&]*))");
  std::string out = std::regex_replace(conninfo, uriPassword, "$1:***@");
  return std::regex_replace(out, keywordPassword, "$1***");
}

}  // namespace hatp::server::pg
