#pragma once
// Small RAII pieces over libpq shared by the PostgreSQL store and the cluster's leases: a
// result, a connection with its prepared statements, and a pool of connections that threads
// borrow one at a time (a libpq connection is not to be used by two threads at once). Errors
// are StoreErrors that name the operation and carry PostgreSQL's message and SQLSTATE. Private
// to server/src.
#include <libpq-fe.h>

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "hatp/server/store.hpp"

namespace hatp::server::pg {

// The SQLSTATE of a unique or primary-key violation.
inline constexpr const char* kUniqueViolation = "23505";

struct ResultDeleter {
  void operator()(PGresult* r) const noexcept { PQclear(r); }
};

class Result {
 public:
  Result() = default;
  explicit Result(PGresult* r) : r_(r) {}
  PGresult* get() const { return r_.get(); }
  int rows() const { return PQntuples(r_.get()); }
  bool isNull(int row, int col) const { return PQgetisnull(r_.get(), row, col) != 0; }
  std::string text(int row, int col) const;
  int64_t integer(int row, int col) const;
  std::string bytes(int row, int col) const;  // a bytea column (text format)
  // Rows affected by INSERT/UPDATE/DELETE.
  int64_t affected() const;

 private:
  std::unique_ptr<PGresult, ResultDeleter> r_;
};

// One parameter of a statement: text, or binary bytes (for bytea columns, which may hold NUL).
struct Param {
  Param(const std::string& s) : data(&s), binary(false) {}  // NOLINT: implicit on purpose
  static Param bytes(const std::string& s) { return Param(s, true); }
  const std::string* data;
  bool binary;

 private:
  Param(const std::string& s, bool b) : data(&s), binary(b) {}
};

struct Statement {
  const char* name;
  const char* sql;
};

// The server may have been restarted or the network cut: the connection is then reset before
// its next use (Pool::borrow), so that one lost connection costs one failed call, not all.
class Connection {
 public:
  Connection(const std::string& conninfo, const std::vector<Statement>& statements);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  PGconn* raw() const { return conn_; }
  bool healthy() const { return PQstatus(conn_) == CONNECTION_OK; }
  // Reconnects and prepares the statements again; throws StoreError when it cannot.
  void reset();

  // Runs SQL without parameters (several statements allowed); throws on error.
  Result exec(const char* op, const std::string& sql);
  // Runs a prepared statement; throws on error.
  Result run(const char* op, const char* statement, const std::vector<Param>& params = {});
  // Runs the prepared statement once per parameter list in one round trip (libpq's pipeline
  // mode) and one implicit transaction: all of them or, on the first error, none (throws).
  // The rows each one affected.
  std::vector<int64_t> runAll(const char* op, const char* statement,
                              const std::vector<std::vector<Param>>& paramLists);
  [[noreturn]] void fail(const char* op, const PGresult* r) const;

 private:
  void connect();
  void prepareAll();

  std::string conninfo_;
  const std::vector<Statement>& statements_;
  PGconn* conn_ = nullptr;
};

class Pool;

// A borrowed connection, given back to the pool when it goes out of scope.
class Lease {
 public:
  Lease(Pool& pool, std::unique_ptr<Connection> c) : pool_(&pool), c_(std::move(c)) {}
  ~Lease();
  Lease(Lease&&) = default;
  Lease& operator=(Lease&&) = delete;
  Connection* operator->() const { return c_.get(); }
  Connection& operator*() const { return *c_; }

 private:
  Pool* pool_;
  std::unique_ptr<Connection> c_;
};

// Up to `size` connections, opened when first needed.
class Pool {
 public:
  Pool(std::string conninfo, std::vector<Statement> statements, size_t size);
  Lease borrow();
  const std::string& conninfo() const { return conninfo_; }

 private:
  friend class Lease;
  void giveBack(std::unique_ptr<Connection> c);

  std::string conninfo_;
  std::vector<Statement> statements_;
  size_t size_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<Connection>> idle_;
  size_t open_ = 0;
};

// BEGIN ... COMMIT on one connection, rolled back when left without commit().
class Transaction {
 public:
  Transaction(Connection& c, const char* op) : c_(c), op_(op) { c_.exec(op_, "BEGIN"); }
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    c_.exec(op_, "COMMIT");
    done_ = true;
  }

 private:
  Connection& c_;
  const char* op_;
  bool done_ = false;
};

// The connection string with any password replaced by "***", for logs and messages.
std::string redacted(const std::string& conninfo);

}  // namespace hatp::server::pg
