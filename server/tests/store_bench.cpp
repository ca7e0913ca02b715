// Throughput of Store::appendUpdate with 1 KiB bodies, single-threaded: the SQLite store with
// synchronous=NORMAL and FULL (SqliteOptions::synchronous), the memory store for reference, and
// raw SQLite inserts grouped N per transaction to size a group-commit design.
//
// Usage: store_bench [directory] [seconds per row] [postgresql://...]   (defaults: the temp
// directory, 2 s, no PostgreSQL). The files go to a fresh subdirectory, removed at the end.
// With a PostgreSQL URL, the PostgreSQL store's rows too (one update per call, and groups of 10
// and 100 per appendUpdates call), in a schema of its own that is dropped at the end.
#include <sqlite3.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

#include "hatp/server/pg_store.hpp"
#include "hatp/server/store.hpp"

using hatp::server::StoredUpdate;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

// A body whose JSON text is exactly 1024 bytes.
json body(int64_t seq) {
  json b = {{"type", "facts"}, {"seq", seq}, {"data", ""}};
  size_t base = b.dump().size();
  b["data"] = std::string(1024 - base, 'x');
  return b;
}

struct Row {
  std::string what;
  std::string sync;
  double perSecond = 0;
  double p50Us = 0;
  double p99Us = 0;
  double maxUs = 0;
};

double percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(i), v.end());
  return v[i];
}

// The row with the median, 99th percentile and maximum of `lat` (microseconds).
Row withLatencies(Row r, std::vector<double>& lat) {
  r.maxUs = *std::max_element(lat.begin(), lat.end());
  r.p99Us = percentile(lat, 0.99);
  r.p50Us = percentile(lat, 0.50);
  return r;
}

// Appends for about `seconds`, timing each call.
Row measureStore(hatp::server::Store& store, const std::string& what, const std::string& sync,
                 double seconds) {
  std::vector<json> bodies;
  for (int i = 0; i < 64; ++i) bodies.push_back(body(i));
  std::vector<double> lat;
  auto start = Clock::now();
  auto deadline = start + std::chrono::duration<double>(seconds);
  int64_t seq = 0;
  while (Clock::now() < deadline) {
    for (int k = 0; k < 50; ++k) {
      ++seq;
      auto t0 = Clock::now();
      store.appendUpdate({"bench", seq, bodies[seq % 64], seq});
      lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    }
  }
  double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  Row r{what, sync, static_cast<double>(seq) / elapsed, 0, 0, 0};
  return withLatencies(std::move(r), lat);
}

// Group commit through Store::appendUpdates, `batch` updates per call; latency per call.
Row measureGroups(hatp::server::Store& store, const std::string& what, int batch, double seconds) {
  std::vector<json> bodies;
  for (int i = 0; i < 64; ++i) bodies.push_back(body(i));
  std::vector<double> lat;
  auto start = Clock::now();
  auto deadline = start + std::chrono::duration<double>(seconds);
  int64_t seq = 0;
  std::vector<StoredUpdate> group;
  while (Clock::now() < deadline) {
    group.clear();
    for (int k = 0; k < batch; ++k, ++seq)
      group.push_back({"group", seq + 1, bodies[seq % 64], seq});
    auto t0 = Clock::now();
    store.appendUpdates(group);
    lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  Row r{what + ", " + std::to_string(batch) + " per call",
        "-",
        static_cast<double>(seq) / elapsed,
        0,
        0,
        0};
  return withLatencies(std::move(r), lat);
}

// The PostgreSQL store's rows, in a fresh schema of the database at `url`.
void measurePostgres(const std::string& url, double seconds, std::vector<Row>& rows) {
  std::string schema = "bench_" + std::to_string(getpid());
  // The schema goes into the URL's `options` (joined to options it already has, such as
  // -csynchronous_commit=off).
  std::string inSchema = url;
  std::string setting = "-csearch_path%3D" + schema;
  if (size_t at = inSchema.find("options="); at != std::string::npos) {
    size_t end = inSchema.find('&', at);
    inSchema.insert(end == std::string::npos ? inSchema.size() : end, "%20" + setting);
  } else {
    inSchema += (inSchema.find('?') == std::string::npos ? "?" : "&") + ("options=" + setting);
  }
  // The sync column: PostgreSQL's synchronous_commit (on unless the URL turns it off).
  const std::string sync = url.find("synchronous_commit%3Doff") != std::string::npos ? "off" : "on";
  auto run = [&](const std::string& sql) {
    std::string cmd = "psql -X -q -d '" + url + "' -c '" + sql + "' >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) throw std::runtime_error("psql failed: " + sql);
  };
  run("CREATE SCHEMA " + schema);
  try {
    auto store = hatp::server::openPostgresStore(inSchema);
    rows.push_back(measureStore(*store, "PostgresStore::appendUpdate", sync, seconds));
    for (int batch : {10, 100})
      rows.push_back(measureGroups(*store, "PostgresStore::appendUpdates", batch, seconds));
  } catch (...) {
    run("DROP SCHEMA " + schema + " CASCADE");
    throw;
  }
  run("DROP SCHEMA " + schema + " CASCADE");
}

// Raw SQLite on the store's schema: `batch` inserts per transaction.
Row measureRawBatch(const std::string& path, const std::string& sync, int batch, double seconds) {
  sqlite3* db = nullptr;
  sqlite3_open(path.c_str(), &db);
  sqlite3_exec(db, ("PRAGMA journal_mode=WAL; PRAGMA synchronous=" + sync).c_str(), nullptr,
               nullptr, nullptr);
  sqlite3_stmt* ins = nullptr;
  sqlite3_prepare_v2(db,
                     "INSERT INTO updates(session_id, seq, body, received_ms) VALUES(?1, ?2, ?3, "
                     "?4) ON CONFLICT(session_id, seq) DO NOTHING",
                     -1, &ins, nullptr);
  std::vector<std::string> texts;
  for (int i = 0; i < 64; ++i) texts.push_back(body(i).dump());
  std::vector<double> lat;
  auto start = Clock::now();
  auto deadline = start + std::chrono::duration<double>(seconds);
  int64_t seq = 0;
  while (Clock::now() < deadline) {
    auto t0 = Clock::now();
    sqlite3_exec(db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr);
    for (int k = 0; k < batch; ++k) {
      ++seq;
      const std::string& t = texts[seq % 64];
      sqlite3_bind_text(ins, 1, "raw", -1, SQLITE_STATIC);
      sqlite3_bind_int64(ins, 2, seq);
      sqlite3_bind_text(ins, 3, t.data(), static_cast<int>(t.size()), SQLITE_STATIC);
      sqlite3_bind_int64(ins, 4, seq);
      if (sqlite3_step(ins) != SQLITE_DONE) std::fprintf(stderr, "%s\n", sqlite3_errmsg(db));
      sqlite3_reset(ins);
    }
    sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
    lat.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  sqlite3_finalize(ins);
  sqlite3_close(db);
  Row r{"raw SQLite, " + std::to_string(batch) + " per commit",
        sync,
        static_cast<double>(seq) / elapsed,
        0,
        0,
        0};
  return withLatencies(std::move(r), lat);
}

}  // namespace

int main(int argc, char** argv) {
  // All files go to a fresh directory (inside the given one, if any), removed at the end.
  std::filesystem::path parent = argc > 1 && *argv[1] ? std::filesystem::path(argv[1])
                                                      : std::filesystem::temp_directory_path();
  std::string tmpl = (parent / "hatp-bench-XXXXXX").string();
  if (!mkdtemp(tmpl.data())) {
    std::perror(("store_bench: mkdtemp in " + parent.string()).c_str());
    return 1;
  }
  const std::string dir = tmpl;
  double seconds = argc > 2 ? std::stod(argv[2]) : 2.0;
  std::printf("store_bench: 1 KiB bodies, single thread, %.1f s per row, in %s\n", seconds,
              dir.c_str());

  std::vector<Row> rows;
  try {
    int n = 0;
    for (const char* sync : {"NORMAL", "FULL"}) {
      std::string path = dir + "/bench-" + std::to_string(n++) + ".db";
      hatp::server::SqliteOptions options;
      options.synchronous = sync;
      auto store = hatp::server::openSqliteStore(path, options);
      rows.push_back(measureStore(*store, "SqliteStore::appendUpdate", sync, seconds));
      std::fflush(stdout);
    }
    for (const char* sync : {"NORMAL", "FULL"}) {
      for (int batch : {1, 10, 100}) {
        std::string path = dir + "/bench-" + std::to_string(n++) + ".db";
        hatp::server::openSqliteStore(path);  // creates the schema
        rows.push_back(measureRawBatch(path, sync, batch, seconds));
      }
    }
    {
      auto store = hatp::server::openSqliteStore(dir + "/bench-group.db");
      for (int batch : {10, 100})
        rows.push_back(measureGroups(*store, "SqliteStore::appendUpdates", batch, seconds));
    }
    if (argc > 3 && *argv[3]) measurePostgres(argv[3], seconds, rows);
    auto mem = hatp::server::openMemoryStore();
    rows.push_back(measureStore(*mem, "MemoryStore::appendUpdate", "-", seconds));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "store_bench: %s\n", e.what());
    std::filesystem::remove_all(dir);
    return 1;
  }

  std::printf("\n%-42s %-7s %12s %12s %12s %12s\n", "what", "sync", "updates/s", "p50 us", "p99 us",
              "max us");
  for (const auto& r : rows)
    std::printf("%-42s %-7s %12.0f %12.1f %12.1f %12.1f\n", r.what.c_str(), r.sync.c_str(),
                r.perSecond, r.p50Us, r.p99Us, r.maxUs);
  std::printf("(raw rows: latency is per commit, not per update; group rows: per call)\n");
  std::filesystem::remove_all(dir);
  return 0;
}
