#include "drivers/frame_pool.h"

#include <cassert>
#include <chrono>
#include <cstdlib>
#include <cstring>

namespace conetrack::drivers {

// ---------------------------------------------------------------- FrameRef

FrameRef::FrameRef(const FrameRef& other) : pool_(other.pool_), slot_(other.slot_) {
  if (pool_) pool_->slots_[slot_].refs.fetch_add(1, std::memory_order_relaxed);
}

FrameRef& FrameRef::operator=(const FrameRef& other) {
  if (this == &other) return *this;
  FrameRef copy(other);
  *this = std::move(copy);
  return *this;
}

FrameRef::FrameRef(FrameRef&& other) noexcept : pool_(std::move(other.pool_)), slot_(other.slot_) {
  other.slot_ = -1;
}

FrameRef& FrameRef::operator=(FrameRef&& other) noexcept {
  if (this == &other) return *this;
  Reset();
  pool_ = std::move(other.pool_);
  slot_ = other.slot_;
  other.slot_ = -1;
  return *this;
}

FrameRef::~FrameRef() { Reset(); }

void FrameRef::Reset() {
  if (pool_) {
    if (pool_->slots_[slot_].refs.fetch_sub(1, std::memory_order_acq_rel) == 1) pool_->Release(slot_);
    pool_.reset();
  }
  slot_ = -1;
}

const FrameInfo& FrameRef::info() const {
  assert(pool_);
  return pool_->slots_[slot_].info;
}

FrameInfo* FrameRef::mutable_info() {
  assert(pool_);
  return &pool_->slots_[slot_].info;
}

const uint8_t* FrameRef::data() const {
  assert(pool_);
  return pool_->slots_[slot_].data;
}

uint8_t* FrameRef::mutable_data() {
  assert(pool_);
  return pool_->slots_[slot_].data;
}

size_t FrameRef::capacity_bytes() const { return pool_ ? pool_->bytes_per_buffer_ : 0; }

cv::Mat FrameRef::grey() const {
  if (!pool_) return cv::Mat();
  const FrameInfo& i = info();
  assert(static_cast<size_t>(i.stride) * i.height <= pool_->bytes_per_buffer_);
  return cv::Mat(i.height, i.width, CV_8UC1, const_cast<uint8_t*>(data()), i.stride);
}

int FrameRef::use_count() const {
  return pool_ ? pool_->slots_[slot_].refs.load(std::memory_order_relaxed) : 0;
}

// ---------------------------------------------------------------- FramePool

std::shared_ptr<FramePool> FramePool::Create(int num_buffers, size_t bytes_per_buffer) {
  assert(num_buffers > 0);
  return std::shared_ptr<FramePool>(new FramePool(num_buffers, bytes_per_buffer));
}

FramePool::FramePool(int num_buffers, size_t bytes_per_buffer)
    : bytes_per_buffer_(bytes_per_buffer), slots_(num_buffers) {
  const size_t aligned = (bytes_per_buffer + 63) / 64 * 64;
  memory_ = static_cast<uint8_t*>(std::aligned_alloc(64, aligned * num_buffers + 64));
  assert(memory_);
  std::memset(memory_, 0, aligned * num_buffers);  // touch the pages now, not in steady state
  free_.reserve(num_buffers);
  for (int i = num_buffers - 1; i >= 0; --i) {
    slots_[i].data = memory_ + aligned * i;
    free_.push_back(i);
  }
}

FramePool::~FramePool() { std::free(memory_); }

FrameRef FramePool::TryAcquire() {
  int slot = -1;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!free_.empty()) {
      slot = free_.back();
      free_.pop_back();
    }
  }
  if (slot < 0) {
    exhausted_.fetch_add(1, std::memory_order_relaxed);
    return FrameRef();
  }
  slots_[slot].info = FrameInfo();
  slots_[slot].refs.store(1, std::memory_order_relaxed);
  return FrameRef(shared_from_this(), slot);
}

int FramePool::num_free() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int>(free_.size());
}

void FramePool::Release(int slot) {
  std::lock_guard<std::mutex> lock(mutex_);
  assert(free_.size() < slots_.size());
  free_.push_back(slot);  // capacity reserved: never reallocates
}

// ---------------------------------------------------------------- FrameRing

FrameRing::FrameRing(int capacity) : capacity_(capacity), items_(capacity) { assert(capacity > 0); }

bool FrameRing::Push(FrameRef frame) {
  FrameRef dropped;  // released outside the lock
  bool ok = true;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (count_ == capacity_) {
      dropped = std::move(items_[head_]);
      head_ = (head_ + 1) % capacity_;
      --count_;
      ++dropped_oldest_;
      ok = false;
    }
    items_[(head_ + count_) % capacity_] = std::move(frame);
    ++count_;
    ++pushed_;
  }
  not_empty_.notify_one();
  if (notifier_) notifier_();
  return ok;
}

bool FrameRing::Pop(FrameRef* frame, int64_t timeout_ns) {
  std::unique_lock<std::mutex> lock(mutex_);
  if (count_ == 0 && timeout_ns > 0 && !closed_) {
    not_empty_.wait_for(lock, std::chrono::nanoseconds(timeout_ns),
                        [this] { return count_ > 0 || closed_; });
  }
  if (count_ == 0) return false;
  *frame = std::move(items_[head_]);
  head_ = (head_ + 1) % capacity_;
  --count_;
  ++popped_;
  return true;
}

FrameRef FrameRing::StealOldest() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (count_ == 0) return FrameRef();
  FrameRef f = std::move(items_[head_]);
  head_ = (head_ + 1) % capacity_;
  --count_;
  ++dropped_oldest_;
  return f;
}

void FrameRing::Close() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
  }
  not_empty_.notify_all();
}

void FrameRing::Reopen() {
  std::lock_guard<std::mutex> lock(mutex_);
  closed_ = false;
}

int FrameRing::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_;
}
uint64_t FrameRing::pushed() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return pushed_;
}
uint64_t FrameRing::popped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return popped_;
}
uint64_t FrameRing::dropped_oldest() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return dropped_oldest_;
}

}  // namespace conetrack::drivers
