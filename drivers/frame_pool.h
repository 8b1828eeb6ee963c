// Preallocated frame buffers and the bounded per-camera ring buffer.
//
// FramePool: a fixed set of image buffers for one camera, allocated once at
// construction. TryAcquire() hands out a free buffer as a FrameRef; the buffer
// returns to the pool when the last FrameRef to it is destroyed. Nothing is
// allocated in steady state (FrameRef copies only touch atomic counters).
//
// FrameRef: a reference-counted handle to one pooled buffer plus its FrameInfo.
// Zero-copy: the Aravis driver lets the camera stream write directly into pool
// memory, and the same bytes travel to the synchroniser and the consumer.
// Copying a FrameRef shares the buffer (read-only by convention once
// published); the producer writes through mutable_data() before publishing.
//
// FrameRing: the bounded queue between one driver's receive thread and the
// consumer (usually the synchroniser). Overflow policy: Push() never waits;
// when the ring is full, the OLDEST queued frame is dropped (its buffer goes
// back to the pool) and counted in dropped_oldest(). The receive thread
// therefore never stalls on a slow consumer, and the consumer always sees the
// most recent frames.
//
// Thread-safety: FramePool and FrameRing are safe for one producer and any
// number of consumers (internally locked, O(1) critical sections). A FrameRef
// object itself is not thread-safe; distinct copies may live on distinct
// threads. The pool outlives every FrameRef (each FrameRef holds a shared_ptr).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <vector>

#include <opencv2/core.hpp>

#include "drivers/frame.h"

namespace conetrack::drivers {

class FramePool;

class FrameRef {
 public:
  FrameRef() = default;
  FrameRef(const FrameRef& other);
  FrameRef& operator=(const FrameRef& other);
  FrameRef(FrameRef&& other) noexcept;
  FrameRef& operator=(FrameRef&& other) noexcept;
  ~FrameRef();

  explicit operator bool() const { return pool_ != nullptr; }
  void Reset();

  const FrameInfo& info() const;
  FrameInfo* mutable_info();
  const uint8_t* data() const;
  uint8_t* mutable_data();
  size_t capacity_bytes() const;
  // Index of the buffer inside its pool (stable for the pool's lifetime).
  int slot() const { return slot_; }
  // Header over the pooled bytes (no copy): CV_8UC1, info().height x info().width,
  // step info().stride. Valid while this FrameRef (or a copy) lives.
  cv::Mat grey() const;
  // Number of FrameRefs sharing this buffer (for tests and assertions).
  int use_count() const;

 private:
  friend class FramePool;
  FrameRef(std::shared_ptr<FramePool> pool, int slot) : pool_(std::move(pool)), slot_(slot) {}
  std::shared_ptr<FramePool> pool_;
  int slot_ = -1;
};

class FramePool : public std::enable_shared_from_this<FramePool> {
 public:
  // num_buffers buffers of bytes_per_buffer bytes each, allocated now
  // (64-byte aligned). Use Create(); the pool must be owned by a shared_ptr.
  static std::shared_ptr<FramePool> Create(int num_buffers, size_t bytes_per_buffer);
  ~FramePool();

  // A free buffer with refcount 1 and a default FrameInfo, or an empty FrameRef
  // when every buffer is in use (never blocks, never allocates).
  FrameRef TryAcquire();

  int num_buffers() const { return static_cast<int>(slots_.size()); }
  int num_free() const;
  size_t bytes_per_buffer() const { return bytes_per_buffer_; }
  // Start address of a slot's memory (for drivers that register pool memory
  // with a DMA engine or an Aravis buffer).
  uint8_t* slot_data(int slot) { return slots_[slot].data; }
  // TryAcquire() calls that found no free buffer.
  uint64_t exhausted_count() const { return exhausted_.load(std::memory_order_relaxed); }

 private:
  friend class FrameRef;
  struct Slot {
    uint8_t* data = nullptr;
    FrameInfo info;
    std::atomic<int> refs{0};
  };
  FramePool(int num_buffers, size_t bytes_per_buffer);
  void Release(int slot);

  size_t bytes_per_buffer_;
  uint8_t* memory_ = nullptr;
  std::vector<Slot> slots_;
  mutable std::mutex mutex_;
  std::vector<int> free_;  // capacity reserved at construction
  std::atomic<uint64_t> exhausted_{0};
};

class FrameRing {
 public:
  explicit FrameRing(int capacity);

  // Enqueue; never waits. If the ring is full the oldest frame is dropped and
  // counted. Returns false iff a frame was dropped to make room.
  bool Push(FrameRef frame);
  // Dequeue the oldest frame, waiting up to timeout_ns (0: do not wait).
  bool Pop(FrameRef* frame, int64_t timeout_ns);
  // Removes and returns the oldest queued frame without counting it as a
  // consumer pop (used by a producer that needs its buffer back); counted in
  // dropped_oldest().
  FrameRef StealOldest();
  // Wakes every waiting Pop() (they return false) until Reopen().
  void Close();
  void Reopen();
  // Called after every Push(), outside the ring's lock, from the producer's
  // thread (set before the producer starts; e.g. to wake a consumer that
  // waits on several rings). Must be cheap and must not block.
  void SetPushNotifier(std::function<void()> notifier) { notifier_ = std::move(notifier); }

  int size() const;
  int capacity() const { return capacity_; }
  uint64_t pushed() const;
  uint64_t popped() const;
  uint64_t dropped_oldest() const;

 private:
  const int capacity_;
  mutable std::mutex mutex_;
  std::condition_variable not_empty_;
  std::vector<FrameRef> items_;  // circular, size capacity_
  int head_ = 0;                 // index of the oldest
  int count_ = 0;
  bool closed_ = false;
  uint64_t pushed_ = 0;
  uint64_t popped_ = 0;
  uint64_t dropped_oldest_ = 0;
  std::function<void()> notifier_;
};

}  // namespace conetrack::drivers
