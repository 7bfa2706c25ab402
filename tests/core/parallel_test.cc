#include "kinetrace/core/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt {
namespace {

// The chunks a run visited, as (begin, end) pairs in increasing order.
std::vector<std::pair<long, long>> Chunks(long n, int threads, long chunk) {
  std::mutex m;
  std::set<std::pair<long, long>> seen;
  ParallelFor(n, threads, chunk, [&](long b, long e) {
    std::lock_guard<std::mutex> lock(m);
    seen.insert({b, e});
  });
  return {seen.begin(), seen.end()};
}

TEST(ParallelFor, ChunksCoverTheRangeOnceAndDoNotDependOnThreads) {
  const std::vector<std::pair<long, long>> one = Chunks(1001, 1, 100);
  ASSERT_EQ(one.size(), 11u);
  EXPECT_EQ(one.front(), std::make_pair(0L, 100L));
  EXPECT_EQ(one.back(), std::make_pair(1000L, 1001L));
  for (std::size_t k = 1; k < one.size(); ++k) EXPECT_EQ(one[k].first, one[k - 1].second);
  for (int t : {2, 3, 8, 0}) EXPECT_EQ(Chunks(1001, t, 100), one) << t << " threads";
}

TEST(ParallelFor, PerIndexResultsAreIdenticalForAnyThreadCount) {
  auto run = [](int threads) {
    std::vector<double> out(5000);
    ParallelFor(5000, threads, 7, [&](long b, long e) {
      for (long i = b; i < e; ++i) {
        double s = 0.0;
        for (long j = 0; j <= i % 97; ++j) s += 1.0 / (1.0 + static_cast<double>(i * j));
        out[i] = s;
      }
    });
    return out;
  };
  const std::vector<double> ref = run(1);
  EXPECT_EQ(run(2), ref);
  EXPECT_EQ(run(5), ref);
}

TEST(ParallelFor, UsesSeveralThreadsWhenAsked) {
  std::mutex m;
  std::set<std::thread::id> ids;
  std::atomic<int> inside{0};
  std::atomic<int> max_inside{0};
  ParallelFor(4, 4, 1, [&](long, long) {
    const int now = ++inside;
    int seen = max_inside.load();
    while (now > seen && !max_inside.compare_exchange_weak(seen, now)) {
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    {
      std::lock_guard<std::mutex> lock(m);
      ids.insert(std::this_thread::get_id());
    }
    --inside;
  });
  EXPECT_GE(ids.size(), 2u);
  EXPECT_GE(max_inside.load(), 2);
}

TEST(ParallelFor, OneThreadRunsInOrderOnTheCallingThread) {
  std::vector<long> order;
  const std::thread::id caller = std::this_thread::get_id();
  bool other_thread = false;
  ParallelFor(10, 1, 3, [&](long b, long) {
    order.push_back(b);
    if (std::this_thread::get_id() != caller) other_thread = true;
  });
  EXPECT_EQ(order, (std::vector<long>{0, 3, 6, 9}));
  EXPECT_FALSE(other_thread);
}

TEST(ParallelFor, EmptyRangeRunsNothing) {
  int calls = 0;
  ParallelFor(0, 4, 10, [&](long, long) { ++calls; });
  ParallelFor(-5, 4, 10, [&](long, long) { ++calls; });
  EXPECT_EQ(calls, 0);
}

TEST(ParallelFor, TheLowestFailingChunksErrorIsRethrownForAnyThreadCount) {
  for (int threads : {1, 2, 4, 16}) {
    try {
      ParallelFor(64, threads, 1, [&](long b, long) {
        // Later chunks fail fast, the lowest failing one late: its error still wins.
        if (b == 9) {
          std::this_thread::sleep_for(std::chrono::milliseconds(30));
          throw std::runtime_error("chunk 9");
        }
        if (b > 9 && b % 5 == 0) throw std::runtime_error("chunk " + std::to_string(b));
      });
      ADD_FAILURE() << "no exception with " << threads << " threads";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "chunk 9") << threads << " threads";
    }
  }
}

TEST(ParallelFor, NoChunkStartsAfterAFailureAboveIt) {
  // Chunks after the failing one take 1 ms each, so even when the failing thread is descheduled
  // for a while between its throw and the failure being recorded, the other worker gets through
  // only a few of them; without the stop all 20 000 would run (10 s on 2 threads).
  std::atomic<long> highest{-1};
  EXPECT_THROW(ParallelFor(20000, 2, 1,
                           [&](long b, long) {
                             long h = highest.load();
                             while (b > h && !highest.compare_exchange_weak(h, b)) {
                             }
                             if (b == 3) throw std::runtime_error("stop");
                             if (b > 3) std::this_thread::sleep_for(std::chrono::milliseconds(1));
                           }),
               std::runtime_error);
  EXPECT_LT(highest.load(), 2000);
}

TEST(ParallelFor, PollRunsOnTheCallingThreadWhileWorkersRun) {
  const std::thread::id caller = std::this_thread::get_id();
  std::atomic<bool> body_on_caller{false};
  std::atomic<long> done{0};
  int polls = 0;
  long last_seen = -1;
  ParallelForOptions o;
  o.threads = 2;
  o.chunk = 1;
  o.poll_ms = 5;
  o.poll = [&]() {
    EXPECT_EQ(std::this_thread::get_id(), caller);
    ++polls;
    last_seen = done.load();
  };
  ParallelFor(6, o, [&](long, long) {
    if (std::this_thread::get_id() == caller) body_on_caller = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    ++done;
  });
  EXPECT_FALSE(body_on_caller.load());
  EXPECT_GE(polls, 2);
  EXPECT_EQ(last_seen, 6);  // the final poll sees everything done
}

TEST(ParallelFor, WithoutTheCallingThreadEveryChunkRunsOnANewThread) {
  const std::thread::id caller = std::this_thread::get_id();
  for (int threads : {1, 3}) {
    std::atomic<int> on_caller{0};
    std::atomic<int> runs{0};
    ParallelForOptions o;
    o.threads = threads;
    o.use_calling_thread = false;
    ParallelFor(5, o, [&](long, long) {
      if (std::this_thread::get_id() == caller) ++on_caller;
      ++runs;
    });
    EXPECT_EQ(runs.load(), 5);
    EXPECT_EQ(on_caller.load(), 0) << threads << " threads";
  }
}

TEST(ParallelFor, ResolveThreadsAndBadOptions) {
  EXPECT_EQ(ResolveThreads(3), 3);
  EXPECT_GE(ResolveThreads(0), 1);
  EXPECT_THROW(ResolveThreads(-1), Error);
  EXPECT_THROW(ParallelFor(10, 1, 0, [](long, long) {}), Error);
  EXPECT_THROW(ParallelFor(10, -2, 1, [](long, long) {}), Error);
}

}  // namespace
}  // namespace kt
