// Group commit (Service::updateGroup, Store::appendUpdates): updates applied together behave
// as if posted one by one, and survive a restart exactly once.
#include <gtest/gtest.h>
#include <unistd.h>

#include <boost/asio/io_context.hpp>
#include <filesystem>

#include "hatp/server/service.hpp"

using namespace hatp::server;
using nlohmann::json;
namespace fs = std::filesystem;

namespace {

const char* kDomain = R"(factdatabase { define entityAttributes Agent { dynamic atom int n; }
X = new Agent; }
HTN { action step(Agent X) { preconditions {}; effects { X.n = X.n + 1; }; } })";

Response call(Service& s, const std::string& method, const std::string& path, json body = {}) {
  Request r;
  r.method = method;
  r.path = path;
  r.body = body.is_null() ? "" : body.dump();
  Response out;
  s.handle(r, [&](Response x) { out = std::move(x); });
  return out;
}

json setN(int n, const std::string& source, int64_t sourceSeq) {
  return {{"source", source},
          {"source_seq", sourceSeq},
          {"changes", {{{"entity", "X"}, {"attribute", "n"}, {"value", n}}}}};
}

struct Dir {
  fs::path path = fs::temp_directory_path() / ("hatp-group-" + std::to_string(::getpid()));
  Dir() { fs::create_directories(path); }
  ~Dir() { fs::remove_all(path); }
};

}  // namespace

TEST(GroupCommit, AppliesInOrderDeduplicatesAndPersistsOnce) {
  Dir dir;
  std::string db = (dir.path / "hatpd.sqlite").string();
  std::string sid;
  {
    boost::asio::io_context io;
    Service s(io, openSqliteStore(db), ServiceConfig{});
    Response d = call(s, "POST", "/v1/domains", {{"name", "counter"}, {"source", kDomain}});
    ASSERT_EQ(d.status, 201) << d.body.dump();
    Response ss = call(s, "POST", "/v1/sessions", {{"domain", d.body["id"]}});
    ASSERT_EQ(ss.status, 201) << ss.body.dump();
    sid = ss.body["id"];
    // 1, 2, a duplicate of 2, a bad one, 3 from another source: in that order.
    json bad = {{"changes", {{{"entity", "NOPE"}, {"attribute", "n"}, {"value", 1}}}}};
    std::vector<Response> rs = s.updateGroup(
        sid, {setN(1, "a", 1), setN(2, "a", 2), setN(9, "a", 2), bad, setN(3, "b", 1)});
    ASSERT_EQ(rs.size(), 5u);
    EXPECT_EQ(rs[0].body["seq"], 1);
    EXPECT_EQ(rs[1].body["seq"], 2);
    EXPECT_EQ(rs[2].body["applied"], false);
    EXPECT_EQ(rs[2].body["last_source_seq"], 2);
    EXPECT_EQ(rs[3].status, 400);
    EXPECT_EQ(rs[3].body["error"]["details"]["path"], "/changes/0");
    EXPECT_EQ(rs[4].body["seq"], 3);
    Response g = call(s, "GET", "/v1/sessions/" + sid);
    EXPECT_EQ(g.body["seq"], 3);
    EXPECT_EQ(g.body["world"]["X"]["n"], 3);
    // The same group again (a re-delivery) changes nothing.
    rs = s.updateGroup(sid, {setN(1, "a", 1), setN(2, "a", 2)});
    EXPECT_EQ(rs[0].body["applied"], false);
    EXPECT_EQ(rs[1].body["applied"], false);
  }
  boost::asio::io_context io;
  Service s(io, openSqliteStore(db), ServiceConfig{});
  s.recover();
  Response g = call(s, "GET", "/v1/sessions/" + sid);
  EXPECT_EQ(g.body["seq"], 3);
  EXPECT_EQ(g.body["world"]["X"]["n"], 3);
  // The per-source numbers came back from the journal.
  std::vector<Response> rs = s.updateGroup(sid, {setN(7, "a", 2), setN(8, "a", 3)});
  EXPECT_EQ(rs[0].body["applied"], false);
  EXPECT_EQ(rs[1].body["seq"], 4);
}

TEST(GroupCommit, UnknownSessionAnswersEach) {
  boost::asio::io_context io;
  Service s(io, openMemoryStore(), ServiceConfig{});
  std::vector<Response> rs = s.updateGroup("s99", {setN(1, "a", 1), setN(2, "a", 2)});
  ASSERT_EQ(rs.size(), 2u);
  EXPECT_EQ(rs[0].status, 404);
  EXPECT_EQ(rs[1].status, 404);
}
