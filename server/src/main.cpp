// hatpd: the planning server.
#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <CLI/CLI.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/signal_set.hpp>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include "embedded_examples.hpp"
#ifdef HATP_WITH_DDS
#include "hatp/dds/dds_bridge.hpp"
#endif
#include "hatp/dds/executor.hpp"
#include "hatp/server/cluster.hpp"
#include "hatp/server/http.hpp"
#include "hatp/server/pg_store.hpp"
#include "hatp/server/service.hpp"

namespace asio = boost::asio;
using namespace hatp::server;

int main(int argc, char** argv) {
  CLI::App app{"hatpd: HATP planning server (JSON over HTTP)"};
  app.set_config("--config", "", "read options from a TOML/INI file");
  std::string listen = "127.0.0.1:8080";
  std::string dataDir = "hatpd-data";
  std::string tokenFile;
  std::string portFile;
  size_t httpThreads = 2;
  bool noDefaults = false;
  ServiceConfig sc;
  HttpConfig hc;
  app.add_option("--listen", listen, "HOST:PORT (port 0: any free port)");
  app.add_option("--data-dir", dataDir,
                 "directory of the SQLite database, or 'none' for memory only");
  std::string storeUri;
  app.add_option("--store", storeUri,
                 "a PostgreSQL connection URI (postgresql://USER@HOST:PORT/DB?...) to keep the "
                 "data in, shared by several hatpd; default: SQLite in --data-dir");
  ClusterConfig cluster;
  app.add_option("--node-id", cluster.nodeId,
                 "with --store: this node's id among several hatpd on one database (sessions "
                 "are leased to one node at a time; docs/api.md#several-nodes)");
  app.add_option("--advertise", cluster.advertise,
                 "HOST:PORT where clients reach this node (redirects point there; default: the "
                 "--listen address with the bound port)");
  app.add_option("--lease-ms", cluster.leaseMs,
                 "session lease time; renewed every third of it, taken over when it expires")
      ->check(CLI::Range(int64_t(300), int64_t(3600000)));
  app.add_option("--workers", sc.workers, "plan worker threads");
  app.add_option("--http-threads", httpThreads, "threads serving HTTP");
  app.add_option("--max-queue", sc.maxQueuedJobs, "plan jobs queued before 503");
  app.add_option("--max-jobs-per-session", sc.maxJobsPerSession,
                 "plan jobs per session before 429");
  app.add_option("--time-limit-ms", sc.defaultTimeLimitMs, "default planning time limit");
  app.add_option("--max-time-limit-ms", sc.maxTimeLimitMs,
                 "largest planning time limit a request may ask");
  app.add_option("--max-body-bytes", hc.maxBodyBytes, "largest request body (413 beyond)");
  size_t bodyMemoryMb = hc.maxBodyMemoryBytes >> 20;
  app.add_option("--max-body-memory-mb", bodyMemoryMb,
                 "request bodies received or handled at once, in MiB; a body beyond it is "
                 "answered 503 before it is read (default 256)")
      ->check(CLI::PositiveNumber);
  app.add_option("--heartbeat-ms", hc.heartbeatMs, "event-stream heartbeat period");
  app.add_option("--max-connections", hc.maxConnections,
                 "connections open at once, event streams included; beyond: 503 and close "
                 "(default: ulimit -n less a reserve, here " +
                     std::to_string(defaultMaxConnections()) + ")")
      ->check(CLI::PositiveNumber);
  app.add_option("--header-timeout-s", hc.headerTimeoutS,
                 "a request's headers must arrive within this (from its first byte, or from "
                 "the accept for a connection's first request; default 10)")
      ->check(CLI::PositiveNumber);
  app.add_option("--body-timeout-s", hc.bodyTimeoutS,
                 "a request's body must arrive within this after its headers (default 60)")
      ->check(CLI::PositiveNumber);
  app.add_option("--idle-timeout-s", hc.idleTimeoutS,
                 "close a keep-alive connection idle this long; also bounds writing an answer "
                 "(default 120)")
      ->check(CLI::PositiveNumber);
  app.add_option(
      "--auth-token-file", tokenFile,
      "require 'Authorization: Bearer <token>' (token in this file; or env HATPD_TOKEN)");
  app.add_option("--port-file", portFile, "write the bound port to this file once listening");
  app.add_flag("--no-defaults", noDefaults, "do not load the embedded example sessions");
  app.add_flag("--log-requests", hc.logRequests, "log every request");
#ifdef HATP_WITH_DDS
  bool dds = false;
  hatp::dds::DdsOptions ddsOptions;
  app.add_flag("--dds", dds, "also serve on Cyclone DDS (updates, statuses, plan dispatch)");
  app.add_option("--dds-domain", ddsOptions.domain, "DDS domain id (default 0)");
  app.add_option("--dds-partition", ddsOptions.partition, "DDS partition (default: none)");
  app.add_option("--dds-security", ddsOptions.securityDir,
                 "DDS Security: authenticate and check access with the certificates and signed "
                 "governance/permissions in this directory (docs/dds.md)");
#endif
  // The store (docs/api.md, "Durability").
  SqliteOptions sqlite;
  app.add_option("--sqlite-sync", sqlite.synchronous,
                 "SQLite synchronous mode: NORMAL (default; a process crash loses nothing "
                 "acknowledged), FULL or EXTRA (every commit fsynced: survives power loss)");
  app.add_option("--sqlite-checkpoint", sqlite.checkpoint,
                 "WAL checkpoints: background (default, off the request path) or commit "
                 "(SQLite's own, in the commit; for comparisons)");
  app.add_option("--store-trace", sqlite.traceFile,
                 "append one line per store write and checkpoint (times, WAL pages) to FILE");
  RetentionConfig& rc = sc.retention;
  double snapshotEveryS = static_cast<double>(rc.snapshotEveryMs) / 1000.0;
  double planMaxAgeS = 0;
  bool archive = false;
  app.add_option("--snapshot-every-updates", rc.snapshotEveryUpdates,
                 "snapshot a session after this many updates (0: not by count; default 1000)");
  app.add_option("--snapshot-every-s", snapshotEveryS,
                 "or this long after its first update since the last snapshot (0: not by time; "
                 "default 60)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--journal-keep", rc.journalKeep,
                 "updates kept in the journal behind a session's snapshot (-1: all; default "
                 "10000)")
      ->check(CLI::Range(int64_t(-1), std::numeric_limits<int64_t>::max()));
  app.add_option("--plan-keep", rc.planKeep,
                 "finished plan versions kept per session besides the current one (-1: all; "
                 "default 100)")
      ->check(CLI::Range(int64_t(-1), std::numeric_limits<int64_t>::max()));
  app.add_option("--plan-max-age-s", planMaxAgeS,
                 "also prune plan versions older than this (0: no age limit, the default)")
      ->check(CLI::NonNegativeNumber);
  app.add_flag("--archive", archive,
               "append pruned journal entries and plan versions to DATA_DIR/archive/*.jsonl "
               "instead of dropping them");
  CLI11_PARSE(app, argc, argv);
  hc.maxBodyMemoryBytes = bodyMemoryMb << 20;
  rc.snapshotEveryMs = static_cast<int64_t>(snapshotEveryS * 1000.0);
  rc.planMaxAgeMs = static_cast<int64_t>(planMaxAgeS * 1000.0);
  if (archive) {
    if (dataDir == "none") {
      spdlog::error("--archive needs a data directory (not --data-dir none)");
      return 2;
    }
    rc.archiveDir = (std::filesystem::path(dataDir) / "archive").string();
  }

  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%e level=%l msg=\"%v\"");
  size_t colon = listen.rfind(':');
  if (colon == std::string::npos) {
    spdlog::error("--listen must be HOST:PORT, got '{}'", listen);
    return 2;
  }
  hc.host = listen.substr(0, colon);
  try {
    int port = std::stoi(listen.substr(colon + 1));
    if (port < 0 || port > 65535) throw std::out_of_range("port");
    hc.port = static_cast<uint16_t>(port);
  } catch (...) {
    spdlog::error("--listen: invalid port in '{}'", listen);
    return 2;
  }
  if (!tokenFile.empty()) {
    std::ifstream in(tokenFile);
    if (!in || !std::getline(in, sc.authToken) || sc.authToken.empty()) {
      spdlog::error("cannot read a token from '{}'", tokenFile);
      return 2;
    }
  } else if (const char* env = std::getenv("HATPD_TOKEN"); env && *env) {
    sc.authToken = env;
  }

  std::unique_ptr<Store> store;
  try {
    if (!storeUri.empty()) {
      if (!isPostgresUri(storeUri)) {
        spdlog::error("--store must be a postgresql:// URI, got '{}'", storeUri);
        return 2;
      }
      store = openPostgresStore(storeUri);
    } else if (dataDir == "none") {
      store = openMemoryStore();
    } else {
      std::filesystem::create_directories(dataDir);
      store = openSqliteStore((std::filesystem::path(dataDir) / "hatpd.sqlite").string(), sqlite);
    }
  } catch (const std::exception& e) {
    spdlog::error("storage: {}", e.what());
    return 2;
  }

  asio::io_context io;
  Service service(io, std::move(store), sc);
  service.recover();
  if (!noDefaults) {
    service.ensureDefault("dwr", hatp::embedded::kDwrDomain, hatp::embedded::kDwrProblem, "dwr");
    service.ensureDefault("cleantable", hatp::embedded::kCleanTableDomain,
                          hatp::embedded::kCleanTableProblem, "cleantable");
  }
  // Execute mode works over HTTP and events alone; DDS adds the bridge's topics.
  hatp::dds::Executor executor(service);
#ifdef HATP_WITH_DDS
  std::unique_ptr<hatp::dds::DdsBridge> bridge;
  if (dds) {
    try {
      bridge = std::make_unique<hatp::dds::DdsBridge>(service, ddsOptions);
    } catch (const std::exception& e) {
      spdlog::error("dds: {}", e.what());
      return 2;
    }
    executor.addSink(bridge.get());
    const char* uri = std::getenv("CYCLONEDDS_URI");
    spdlog::info("dds: domain {} partition '{}' config {} security {}", ddsOptions.domain,
                 ddsOptions.partition, uri && *uri ? "CYCLONEDDS_URI" : "loopback",
                 ddsOptions.securityDir.empty() ? "off" : ddsOptions.securityDir);
  }
#endif
  executor.start();
#ifdef HATP_WITH_DDS
  if (bridge) bridge->start();
#endif
  HttpServer server(io, service, hc);
  if (rlimit limit{}; getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY &&
                      server.maxConnections() + 32 > limit.rlim_cur)
    spdlog::warn(
        "--max-connections {} leaves too few of the {} descriptors (ulimit -n) for the rest: "
        "accept will pause when they run out",
        server.maxConnections(), limit.rlim_cur);
  uint16_t port;
  try {
    port = server.listen();
  } catch (const std::exception& e) {
    spdlog::error("{}", e.what());
    return 2;
  }
  if (!portFile.empty()) {
    std::ofstream out(portFile + ".tmp");
    out << port << "\n";
    out.close();
    std::filesystem::rename(portFile + ".tmp", portFile);
  }
  std::unique_ptr<Cluster> nodes;
  if (!cluster.nodeId.empty()) {
    // The DDS bridge would apply updates to, and dispatch from, sessions other nodes own.
    if (dds) {
      spdlog::error("--dds with --node-id is not supported yet: run the DDS front end on a "
                    "single hatpd (issue 20)");
      return 2;
    }
    if (storeUri.empty()) {
      spdlog::error("--node-id needs --store postgresql://... (the nodes share its database)");
      return 2;
    }
    if (cluster.advertise.empty()) cluster.advertise = hc.host + ":" + std::to_string(port);
    try {
      nodes = std::make_unique<Cluster>(storeUri, cluster);
      service.setOwnership(nodes.get());
      nodes->start([&service](const std::string& id) { service.adoptSession(id); });
    } catch (const std::exception& e) {
      spdlog::error("cluster: {}", e.what());
      return 2;
    }
  }
  spdlog::info(
      "listening on {}:{} {}={} workers={} auth={} max_connections={} snapshot_every={} "
      "updates/{} s journal_keep={} plan_keep={}",
      hc.host, port, storeUri.empty() ? "data_dir" : "store",
      storeUri.empty() ? dataDir : redactedConninfo(storeUri), sc.workers,
      sc.authToken.empty() ? "off" : "bearer", server.maxConnections(), rc.snapshotEveryUpdates,
      snapshotEveryS, rc.journalKeep, rc.planKeep);

  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code&, int sig) {
    spdlog::info("signal {}: shutting down", sig);
    server.stop();
    service.shutdown();
    io.stop();
  });
  std::vector<std::thread> threads;
  for (size_t i = 1; i < std::max<size_t>(1, httpThreads); ++i)
    threads.emplace_back([&] { io.run(); });
  io.run();
  for (auto& t : threads) t.join();
  if (nodes) {
    nodes->stop();
    nodes->releaseAll();
  }
#ifdef HATP_WITH_DDS
  if (bridge) bridge->stop();
#endif
  executor.stop();
  service.shutdown();
  spdlog::info("stopped");
  return 0;
}
