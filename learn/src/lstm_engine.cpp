#include "blocks/learn/lstm_engine.h"

#include <algorithm>
#include <chrono>
#include <string>

#include "activations.h"

namespace blocks::learn {

namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// Spins (the other core is normally a few microseconds away), then yields so that an
// oversubscribed machine still makes progress.
template <typename Ready>
void SpinUntil(const Ready& ready) {
  for (int i = 0; !ready(); ++i) {
    if (i < (1 << 14)) {
      CpuRelax();
    } else {
      std::this_thread::yield();
    }
  }
}

// How long the idle worker keeps spinning for the next sequence before it sleeps: back-to-back
// predictions (an episode predicts source then target) then skip the wake-up.
constexpr auto kWorkerSpin = std::chrono::microseconds(500);

}  // namespace

LstmEngine::LstmEngine(const LstmParams<float>& params, const MatF& word_gates, int threads) {
  hidden_ = params.hidden();
  vocab_ = static_cast<int>(word_gates.cols());
  BLOCKS_CHECK(word_gates.rows() == 4 * hidden_, "word-gate table rows " + std::to_string(word_gates.rows()));
  BLOCKS_CHECK(threads >= 1, "LSTM engine threads " + std::to_string(threads));
  const int parts = hidden_ >= kParts ? kParts : 1;
  threads_ = std::min(threads, parts);
  for (int p = 0; p < parts; ++p) {
    Part q;
    q.first_unit = hidden_ * p / parts;
    q.units = hidden_ * (p + 1) / parts - q.first_unit;
    q.wh.resize(4 * q.units, hidden_);
    q.table.resize(4 * q.units, vocab_);
    for (int gate = 0; gate < 4; ++gate) {
      q.wh.middleRows(gate * q.units, q.units) = params.wh.middleRows(gate * hidden_ + q.first_unit, q.units);
      q.table.middleRows(gate * q.units, q.units) = word_gates.middleRows(gate * hidden_ + q.first_unit, q.units);
    }
    q.gates.resize(4 * q.units);
    q.cell.resize(q.units);
    parts_.push_back(std::move(q));
  }
  h_[0].setZero(hidden_);
  h_[1].setZero(hidden_);
  if (threads_ > 1) worker_ = std::thread([this] { WorkerLoop(); });
}

LstmEngine::~LstmEngine() {
  if (worker_.joinable()) {
    stop_.store(true, std::memory_order_release);
    job_.fetch_add(1, std::memory_order_release);
    job_.notify_one();
    worker_.join();
  }
}

void LstmEngine::Step(int p, int t, int id) {
  Part& q = parts_[static_cast<size_t>(p)];
  const int u = q.units;
  q.gates = q.table.col(id);
  if (t > 0) q.gates.noalias() += q.wh * h_[t % 2];
  SigmoidInPlace(q.gates.head(2 * u));  // i, f
  q.gates.segment(2 * u, u) = q.gates.segment(2 * u, u).array().tanh().matrix();
  SigmoidInPlace(q.gates.tail(u));  // o
  if (t == 0) {
    q.cell = q.gates.head(u).cwiseProduct(q.gates.segment(2 * u, u));
  } else {
    q.cell = q.gates.segment(u, u).cwiseProduct(q.cell) + q.gates.head(u).cwiseProduct(q.gates.segment(2 * u, u));
  }
  h_[(t + 1) % 2].segment(q.first_unit, u) = q.gates.tail(u).cwiseProduct(q.cell.array().tanh().matrix());
}

void LstmEngine::RunPart(int p) {
  const std::vector<int>& ids = *ids_;
  std::atomic<int>& mine = progress_[p].steps;
  const std::atomic<int>& other = progress_[1 - p].steps;
  // The caller frees `ids` once this part's last step is published: no access after that store.
  const int n = static_cast<int>(ids.size());
  for (int t = 0; t < n; ++t) {
    // Step t reads every unit of h_[t % 2], which the other part finished at its step t - 1.
    if (t > 0) SpinUntil([&] { return other.load(std::memory_order_acquire) >= t; });
    Step(p, t, ids[static_cast<size_t>(t)]);
    mine.store(t + 1, std::memory_order_release);
  }
}

void LstmEngine::WorkerLoop() {
  std::uint64_t seen = 0;
  for (;;) {
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 1; job_.load(std::memory_order_acquire) == seen; ++i) {
      CpuRelax();
      if (i % 256 == 0 && std::chrono::steady_clock::now() - t0 > kWorkerSpin) job_.wait(seen, std::memory_order_acquire);
    }
    seen = job_.load(std::memory_order_acquire);
    if (stop_.load(std::memory_order_acquire)) return;
    RunPart(1);
  }
}

VecF LstmEngine::LastHidden(const std::vector<int>& ids) {
  BLOCKS_CHECK(!ids.empty(), "LSTM engine: empty sequence");
  for (const int id : ids) BLOCKS_CHECK(id >= 0 && id < vocab_, "LSTM engine: word id " + std::to_string(id));
  const std::lock_guard<std::mutex> lock(mutex_);
  const int n = static_cast<int>(ids.size());
  ids_ = &ids;
  for (auto& p : progress_) p.steps.store(0, std::memory_order_relaxed);
  if (parts_.size() == 1) {
    for (int t = 0; t < n; ++t) Step(0, t, ids[static_cast<size_t>(t)]);
  } else if (threads_ == 1) {
    for (int t = 0; t < n; ++t)
      for (int p = 0; p < kParts; ++p) Step(p, t, ids[static_cast<size_t>(t)]);
  } else {
    job_.fetch_add(1, std::memory_order_release);  // publishes ids_ and the zeroed progress
    job_.notify_one();
    RunPart(0);
    SpinUntil([&] { return progress_[1].steps.load(std::memory_order_acquire) >= n; });
  }
  ids_ = nullptr;
  return h_[n % 2];
}

}  // namespace blocks::learn
