// Tests of FramePool / FrameRef / FrameRing: no allocation in steady state,
// drop-oldest overflow with its counter, zero-copy hand-off, and the
// producer-side buffer recovery (AcquireWritable).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <thread>
#include <vector>

#include "drivers/frame_pool.h"
#include "drivers/latency_stats.h"
#include "drivers/sources_internal.h"

// Counts every global operator new in this test binary (all threads), so that
// a steady-state loop can assert that it allocates nothing.
static std::atomic<long> g_allocations{0};
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

namespace conetrack::drivers {
namespace {

FrameRef MakeFrame(FramePool& pool, int camera, uint64_t id) {
  FrameRef f = pool.TryAcquire();
  if (!f) return f;
  FrameInfo* i = f.mutable_info();
  i->camera_index = camera;
  i->camera_frame_id = id;
  i->width = 8;
  i->height = 4;
  i->stride = 8;
  i->host_timestamp_ns = HostNowNs();
  f.mutable_data()[0] = static_cast<uint8_t>(id);
  return f;
}

TEST(FramePool, AcquireReleaseAndExhaustion) {
  auto pool = FramePool::Create(3, 32);
  EXPECT_EQ(pool->num_buffers(), 3);
  EXPECT_EQ(pool->num_free(), 3);
  std::vector<FrameRef> held;
  for (int i = 0; i < 3; ++i) {
    held.push_back(pool->TryAcquire());
    ASSERT_TRUE(held.back());
    EXPECT_EQ(held.back().use_count(), 1);
    // 64-byte aligned slots.
    EXPECT_EQ(reinterpret_cast<uintptr_t>(held.back().data()) % 64, 0u);
  }
  EXPECT_EQ(pool->num_free(), 0);
  EXPECT_FALSE(pool->TryAcquire());
  EXPECT_EQ(pool->exhausted_count(), 1u);
  // A copy shares the buffer; the buffer returns only when the last copy dies.
  FrameRef copy = held[0];
  EXPECT_EQ(copy.use_count(), 2);
  EXPECT_EQ(copy.data(), held[0].data());
  held[0].Reset();
  EXPECT_EQ(pool->num_free(), 0);
  copy.Reset();
  EXPECT_EQ(pool->num_free(), 1);
  // Moves do not change the count.
  FrameRef moved = std::move(held[1]);
  EXPECT_FALSE(held[1]);
  EXPECT_EQ(moved.use_count(), 1);
  held.clear();
  moved.Reset();
  EXPECT_EQ(pool->num_free(), 3);
}

TEST(FramePool, FrameKeepsPoolAliveAfterOwnerDropsIt) {
  FrameRef f;
  {
    auto pool = FramePool::Create(2, 16);
    f = pool->TryAcquire();
    f.mutable_data()[15] = 42;
  }
  ASSERT_TRUE(f);
  EXPECT_EQ(f.data()[15], 42);
  f.Reset();  // must not crash: the FrameRef held the last reference to the pool
}

TEST(FrameRing, DropsOldestWhenFullAndCountsIt) {
  auto pool = FramePool::Create(16, 32);
  FrameRing ring(4);
  int drops = 0;
  for (uint64_t id = 0; id < 10; ++id) drops += ring.Push(MakeFrame(*pool, 0, id)) ? 0 : 1;
  EXPECT_EQ(drops, 6);
  EXPECT_EQ(ring.dropped_oldest(), 6u);
  EXPECT_EQ(ring.pushed(), 10u);
  EXPECT_EQ(ring.size(), 4);
  // The dropped frames' buffers went back to the pool at once.
  EXPECT_EQ(pool->num_free(), 16 - 4);
  // The survivors are the 4 most recent, oldest first.
  FrameRef f;
  for (uint64_t id = 6; id < 10; ++id) {
    ASSERT_TRUE(ring.Pop(&f, 0));
    EXPECT_EQ(f.info().camera_frame_id, id);
  }
  EXPECT_FALSE(ring.Pop(&f, 0));
  EXPECT_EQ(ring.popped(), 4u);
  f.Reset();
  EXPECT_EQ(pool->num_free(), 16);
}

TEST(FrameRing, PopWaitsAndCloseWakesWaiters) {
  FrameRing ring(2);
  auto pool = FramePool::Create(2, 8);
  std::thread producer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    ring.Push(MakeFrame(*pool, 0, 7));
  });
  FrameRef f;
  ASSERT_TRUE(ring.Pop(&f, 5'000'000'000));
  EXPECT_EQ(f.info().camera_frame_id, 7u);
  producer.join();
  std::thread closer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    ring.Close();
  });
  EXPECT_FALSE(ring.Pop(&f, 60'000'000'000));  // returns at Close, not after 60 s
  closer.join();
  ring.Reopen();
  ring.Push(MakeFrame(*pool, 0, 8));
  EXPECT_TRUE(ring.Pop(&f, 0));
}

TEST(FrameRing, ZeroCopyHandOff) {
  // The bytes the producer wrote are the bytes the consumer reads: same
  // address as the pool slot, through ring, copies and the cv::Mat header.
  auto pool = FramePool::Create(4, 8 * 4);
  FrameRing ring(4);
  FrameRef f = MakeFrame(*pool, 2, 5);
  const int slot = f.slot();
  uint8_t* slot_memory = pool->slot_data(slot);
  EXPECT_EQ(f.data(), slot_memory);
  ring.Push(std::move(f));
  FrameRef got;
  ASSERT_TRUE(ring.Pop(&got, 0));
  EXPECT_EQ(got.slot(), slot);
  EXPECT_EQ(got.data(), slot_memory);
  EXPECT_EQ(got.data()[0], 5);
  cv::Mat m = got.grey();
  EXPECT_EQ(m.data, slot_memory);
  EXPECT_EQ(m.cols, 8);
  EXPECT_EQ(m.rows, 4);
  EXPECT_EQ(m.step[0], 8u);
  FrameRef shared = got;
  EXPECT_EQ(shared.data(), slot_memory);
  EXPECT_EQ(got.use_count(), 2);
}

TEST(FrameRing, NoAllocationInSteadyState) {
  auto pool = FramePool::Create(8, 800 * 600);
  FrameRing ring(4);
  LatencyWindow latency(256);
  FrameRef f, copy;
  // Warm-up (nothing should allocate here either, but do not count it).
  for (uint64_t id = 0; id < 8; ++id) ring.Push(MakeFrame(*pool, 0, id));
  while (ring.Pop(&f, 0)) {
  }
  f.Reset();
  const long before = g_allocations.load();
  uint64_t dropped_before = ring.dropped_oldest();
  for (uint64_t id = 0; id < 10000; ++id) {
    FrameRef g = MakeFrame(*pool, 0, id);
    if (!g) g = internal::AcquireWritable(pool.get(), &ring);
    ASSERT_TRUE(g);
    ring.Push(std::move(g));
    if (id % 3 == 0 && ring.Pop(&f, 0)) {  // a consumer slower than the producer
      copy = f;                             // shared downstream
      latency.Add(HostNowNs() - f.info().host_timestamp_ns);
      f.Reset();
      copy.Reset();
    }
  }
  const long after = g_allocations.load();
  EXPECT_EQ(after - before, 0) << "allocations in the acquire/push/pop/release loop";
  EXPECT_GT(ring.dropped_oldest(), dropped_before);
  EXPECT_EQ(ring.pushed() - ring.popped() - ring.dropped_oldest(), static_cast<uint64_t>(ring.size()));
}

TEST(FrameRing, AcquireWritableStealsOldestQueuedFrameWhenPoolIsEmpty) {
  auto pool = FramePool::Create(3, 16);
  FrameRing ring(8);
  for (uint64_t id = 0; id < 3; ++id) ring.Push(MakeFrame(*pool, 0, id));
  EXPECT_EQ(pool->num_free(), 0);
  FrameRef w = internal::AcquireWritable(pool.get(), &ring);
  ASSERT_TRUE(w);  // frame 0's buffer, reused
  EXPECT_EQ(ring.dropped_oldest(), 1u);
  FrameRef f;
  ASSERT_TRUE(ring.Pop(&f, 0));
  EXPECT_EQ(f.info().camera_frame_id, 1u);
  // When the consumer still holds the oldest queued frame (a copy), it is
  // dropped from the ring but its buffer is not reused under the consumer.
  FrameRef held;
  ASSERT_TRUE(ring.Pop(&held, 0));  // frame 2
  ring.Push(held);                  // queued, and still held by the consumer
  FrameRef g = internal::AcquireWritable(pool.get(), &ring);
  EXPECT_FALSE(g);
  EXPECT_EQ(ring.size(), 0);
  EXPECT_EQ(held.use_count(), 1);
  EXPECT_EQ(held.info().camera_frame_id, 2u);
}

TEST(LatencyWindow, Percentiles) {
  LatencyWindow w(1000);
  for (int i = 1; i <= 1000; ++i) w.Add(i * 1000);  // 1..1000 us
  const LatencySummary s = w.Summary();
  EXPECT_EQ(s.count, 1000u);
  EXPECT_NEAR(s.median_us, 500, 1.5);
  EXPECT_NEAR(s.p99_us, 990, 1.5);
  EXPECT_DOUBLE_EQ(s.max_us, 1000);
  // The window keeps the most recent samples.
  for (int i = 0; i < 1000; ++i) w.Add(5000);
  EXPECT_DOUBLE_EQ(w.Summary().median_us, 5);
  EXPECT_EQ(w.Summary().count, 2000u);
}

}  // namespace
}  // namespace conetrack::drivers
