// A session's event stream (issue 18, defect 4): ids strictly increasing in the order every
// listener receives them, whatever threads publish at once (the executor and the workers do).
#include <gtest/gtest.h>

#include <atomic>
#include <mutex>
#include <thread>
#include <vector>

#include "hatp/server/service.hpp"

using hatp::server::Event;
using hatp::server::EventLog;

TEST(EventLog, ListenersReceiveEventsInIdOrderUnderConcurrentPublishers) {
  EventLog log(100000);
  std::vector<uint64_t> a, b;  // each listener's ids, in arrival order
  std::mutex ma, mb;
  std::vector<Event> backlog;
  log.subscribe(
      0,
      [&](const Event& e) {
        std::lock_guard lock(ma);
        a.push_back(e.id);
      },
      backlog);
  log.subscribe(
      0,
      [&](const Event& e) {
        std::lock_guard lock(mb);
        b.push_back(e.id);
      },
      backlog);
  constexpr int kThreads = 4, kEach = 5000;
  std::atomic<bool> go{false};
  std::vector<std::thread> publishers;
  for (int t = 0; t < kThreads; ++t)
    publishers.emplace_back([&, t] {
      while (!go) std::this_thread::yield();
      for (int i = 0; i < kEach; ++i) log.publish("tick", {{"thread", t}, {"i", i}});
    });
  go = true;
  for (auto& p : publishers) p.join();
  for (const auto* ids : {&a, &b}) {
    ASSERT_EQ(ids->size(), size_t(kThreads * kEach));
    size_t inversions = 0;
    for (size_t i = 1; i < ids->size(); ++i) inversions += (*ids)[i] <= (*ids)[i - 1];
    EXPECT_EQ(inversions, 0u);
  }
}

// A subscriber that resumes after event N gets N+1... exactly once each, from the backlog and
// then live, with publishers running meanwhile.
TEST(EventLog, ResumingAfterAnIdMissesNothingAndRepeatsNothing) {
  EventLog log(100000);
  std::atomic<bool> stop{false};
  std::thread publisher([&] {
    while (!stop) log.publish("tick", nullptr);
  });
  while (log.publish("tick", nullptr) < 2000) {
  }
  std::vector<uint64_t> got;
  std::mutex m;
  std::vector<Event> backlog;
  const uint64_t after = 1000;
  uint64_t token = log.subscribe(
      after,
      [&](const Event& e) {
        std::lock_guard lock(m);
        got.push_back(e.id);
      },
      backlog);
  while (log.publish("tick", nullptr) < 6000) {
  }
  stop = true;
  publisher.join();
  log.unsubscribe(token);
  std::vector<uint64_t> all;
  for (const Event& e : backlog) all.push_back(e.id);
  {
    std::lock_guard lock(m);
    all.insert(all.end(), got.begin(), got.end());
  }
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.front(), after + 1);
  for (size_t i = 1; i < all.size(); ++i) ASSERT_EQ(all[i], all[i - 1] + 1) << i;
}
