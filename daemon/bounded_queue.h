// BoundedQueue: the queue between two pipeline stages.
//
// Purpose: bounded hand-over of frame sets from one stage thread to the next.
// Live mode: Push() never waits; when the queue is full the OLDEST element is
// dropped (whole frame sets, counted in dropped()), so latency stays bounded
// and the producer (acquisition) never blocks. Deterministic mode (replay,
// benchmarks): PushWait() waits for room, so nothing is dropped.
//
// Thread-safety: any number of producers and consumers.
#pragma once

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>

namespace conetrack::daemon {

template <typename T>
class BoundedQueue {
 public:
  explicit BoundedQueue(int capacity) : capacity_(capacity < 1 ? 1 : capacity) {}

  // Returns false when an element had to be dropped to make room.
  bool Push(T value, bool keep = false) {
    bool dropped = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (static_cast<int>(items_.size()) >= capacity_) {
        for (auto it = items_.begin(); it != items_.end(); ++it) {
          if (!it->keep) {
            items_.erase(it);
            ++dropped_;
            dropped = true;
            break;
          }
        }
      }
      items_.push_back(Entry{std::move(value), keep});
      ++pushed_;
      max_size_ = std::max(max_size_, static_cast<int>(items_.size()));
    }
    not_empty_.notify_one();
    return !dropped;
  }
  // Waits for room (deterministic mode). False when closed.
  bool PushWait(T value) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      not_full_.wait(lock, [&] { return closed_ || static_cast<int>(items_.size()) < capacity_; });
      if (closed_) return false;
      items_.push_back(Entry{std::move(value), false});
      ++pushed_;
      max_size_ = std::max(max_size_, static_cast<int>(items_.size()));
    }
    not_empty_.notify_one();
    return true;
  }
  // Waits up to timeout for an element. False on timeout or when closed and empty.
  bool Pop(T* out, std::chrono::milliseconds timeout) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (!not_empty_.wait_for(lock, timeout, [&] { return closed_ || !items_.empty(); })) return false;
      if (items_.empty()) return false;
      *out = std::move(items_.front().value);
      items_.pop_front();
    }
    not_full_.notify_one();
    return true;
  }
  // Drops the oldest elements not marked keep until at most n are left
  // (counted in dropped()). Returns how many were dropped.
  int TrimTo(int n) {
    int count = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      for (auto it = items_.begin(); it != items_.end() && static_cast<int>(items_.size()) > n;) {
        if (it->keep) {
          ++it;
          continue;
        }
        it = items_.erase(it);
        ++dropped_;
        ++count;
      }
    }
    if (count > 0) not_full_.notify_all();
    return count;
  }
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    not_empty_.notify_all();
    not_full_.notify_all();
  }
  bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }
  int size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return static_cast<int>(items_.size());
  }
  int capacity() const { return capacity_; }
  // The most elements held at once since construction.
  int max_size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return max_size_;
  }
  uint64_t dropped() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return dropped_;
  }
  uint64_t pushed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return pushed_;
  }

 private:
  const int capacity_;
  mutable std::mutex mutex_;
  std::condition_variable not_empty_, not_full_;
  struct Entry {
    T value;
    bool keep;
  };
  std::deque<Entry> items_;
  bool closed_ = false;
  uint64_t dropped_ = 0, pushed_ = 0;
  int max_size_ = 0;
};

}  // namespace conetrack::daemon
