#pragma once
// A real PostgreSQL server for the C++ tests (pg_server.py starts it from Debian's binaries).
// Under CTest the fixture `hatp_pg` starts one server for the whole run and names its state
// directory in HATP_TEST_PG_STATE; a test binary run by hand starts its own on first use and
// stops it at exit. Each test gets a schema of its own (PgSchema), so tests run in parallel on
// one server.
#include <gtest/gtest.h>
#include <libpq-fe.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <stdexcept>
#include <string>

namespace hatp::server::testing {

struct PgServerInfo {
  std::string url;     // postgresql://...; empty when unavailable
  std::string reason;  // why there is no server
};

inline std::string readLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}

inline const PgServerInfo& pgServer() {
  static PgServerInfo info;
  static std::once_flag once;
  std::call_once(once, [] {
    std::string state;
    if (const char* env = std::getenv("HATP_TEST_PG_STATE"); env && *env) {
      state = env;
    } else {
      static std::string own =
          (std::filesystem::temp_directory_path() / ("hatp-pg-state-" + std::to_string(getpid())))
              .string();
      state = own;
      std::string cmd =
          std::string("python3 '") + HATP_PG_SERVER_SCRIPT + "' start '" + state + "' >/dev/null";
      if (std::system(cmd.c_str()) != 0) {
        info.reason = "pg_server.py start failed (see " + state + ")";
        return;
      }
      std::atexit([] {
        std::string stop =
            std::string("python3 '") + HATP_PG_SERVER_SCRIPT + "' stop '" + own + "' >/dev/null";
        if (std::system(stop.c_str()) != 0) std::fprintf(stderr, "pg_server.py stop failed\n");
      });
    }
    if (std::filesystem::exists(state + "/url")) {
      info.url = readLine(state + "/url");
    } else if (std::filesystem::exists(state + "/unavailable")) {
      info.reason = readLine(state + "/unavailable");
    } else {
      info.reason = "no PostgreSQL server state in " + state;
    }
  });
  return info;
}

// Runs SQL on the server's `postgres` database; throws with PostgreSQL's message.
inline std::string pgExec(const std::string& url, const std::string& sql) {
  PGconn* c = PQconnectdb(url.c_str());
  if (PQstatus(c) != CONNECTION_OK) {
    std::string msg = PQerrorMessage(c);
    PQfinish(c);
    throw std::runtime_error("connect " + url + ": " + msg);
  }
  PQsetNoticeProcessor(
      c, [](void*, const char*) {}, nullptr);
  PGresult* r = PQexec(c, sql.c_str());
  ExecStatusType s = PQresultStatus(r);
  std::string out;
  if (s == PGRES_TUPLES_OK && PQntuples(r) > 0) out = PQgetvalue(r, 0, 0);
  std::string msg = PQresultErrorMessage(r);
  PQclear(r);
  PQfinish(c);
  if (s != PGRES_COMMAND_OK && s != PGRES_TUPLES_OK)
    throw std::runtime_error("SQL '" + sql + "': " + msg);
  return out;
}

// A schema of its own on the test server, dropped with its tables at the end.
class PgSchema {
 public:
  PgSchema() {
    static std::atomic<int> counter{0};
    name_ = "t" + std::to_string(getpid()) + "_" + std::to_string(counter++);
    pgExec(pgServer().url, "CREATE SCHEMA " + name_);
  }
  ~PgSchema() {
    try {
      pgExec(pgServer().url, "DROP SCHEMA " + name_ + " CASCADE");
    } catch (const std::exception&) {
      // the server may be gone at exit; its directory is removed anyway
    }
  }
  PgSchema(const PgSchema&) = delete;
  PgSchema& operator=(const PgSchema&) = delete;
  const std::string& name() const { return name_; }
  // A connection URL whose current schema is this one. Its connections are named after the
  // schema (application_name), so that a test ends only its own (endConnections).
  std::string url() const {
    return pgServer().url + "?options=-csearch_path%3D" + name_ + "&application_name=" + name_;
  }
  // Ends this schema's connections but the caller's, as a restart of PostgreSQL or a network
  // cut would; tests running in parallel on the same server keep theirs.
  void endConnections() const {
    exec(
        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE pid <> pg_backend_pid() "
        "AND application_name = '" +
        name_ + "'");
  }
  std::string exec(const std::string& sql) const { return pgExec(url(), sql); }

 private:
  std::string name_;
};

#define HATP_REQUIRE_PG()                                                              \
  do {                                                                                 \
    if (::hatp::server::testing::pgServer().url.empty())                               \
      GTEST_SKIP() << "no PostgreSQL: " << ::hatp::server::testing::pgServer().reason; \
  } while (0)

}  // namespace hatp::server::testing
