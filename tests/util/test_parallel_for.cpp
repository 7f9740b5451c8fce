// parallel_for_each (util/parallel_for.h): every index once, errors rethrown,
// progress ticks on the calling thread.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <stdexcept>
#include <thread>
#include <vector>

#include "util/parallel_for.h"

using namespace tulip;

TEST(ParallelFor, EveryIndexExactlyOnceOnAnyThreadCount) {
  for (int threads : {0, 1, 2, 5}) {
    std::vector<std::atomic<int>> hits(1000);
    parallel_for_each(hits.size(), threads, [&](size_t i) { ++hits[i]; });
    for (size_t i = 0; i < hits.size(); ++i) ASSERT_EQ(hits[i].load(), 1) << "threads " << threads << " index " << i;
  }
  parallel_for_each(0, 4, [](size_t) { FAIL() << "no index for n = 0"; });
  EXPECT_GE(resolve_threads(0), 1);
  EXPECT_EQ(resolve_threads(3), 3);
}

TEST(ParallelFor, TheFirstErrorStopsNewWorkAndIsRethrown) {
  for (int threads : {1, 3}) {
    std::atomic<int> ran{0};
    EXPECT_THROW(parallel_for_each(10000, threads,
                                   [&](size_t i) {
                                     ++ran;
                                     if (i == 5) throw std::runtime_error("job five");
                                     // Jobs that take a moment: the other workers cannot
                                     // finish all 10000 while the thrower is descheduled.
                                     std::this_thread::sleep_for(std::chrono::microseconds(50));
                                   }),
                 std::runtime_error);
    EXPECT_LT(ran.load(), 10000) << "threads " << threads;
  }
}

TEST(ParallelFor, TicksOnTheCallingThreadAndOnceAtTheEnd) {
  for (int threads : {1, 2}) {
    const auto caller = std::this_thread::get_id();
    std::vector<size_t> ticks;
    parallel_for_each(
        20, threads, [](size_t) { std::this_thread::sleep_for(std::chrono::milliseconds(5)); },
        [&](size_t done) {
          EXPECT_EQ(std::this_thread::get_id(), caller);
          ticks.push_back(done);
        },
        std::chrono::milliseconds(10));
    ASSERT_GE(ticks.size(), 2u) << "threads " << threads;
    EXPECT_EQ(ticks.back(), 20u);
    for (size_t k = 1; k < ticks.size(); ++k) EXPECT_LE(ticks[k - 1], ticks[k]);
  }
}
