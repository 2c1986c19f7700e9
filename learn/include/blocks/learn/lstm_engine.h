// Single-sequence LSTM inference, split by hidden unit across the machine's cores.
//
// One instruction at a time (an interactive session, an episode) is latency-bound: each word
// multiplies the (4H, H) recurrent matrix (1 MB at H = 256) by the hidden state, and that matrix
// does not stay in one core's L2 cache beside everything else. The engine cuts the hidden units
// into two parts, each with its own contiguous (4H/2, H) slice of the recurrent matrix (512 KB)
// and of the per-word input-gate table; each part computes the gates, cell and hidden state of
// its own units, and the parts meet once per word (a spin barrier) to exchange hidden states.
//
// The parts are the same whatever the thread count, and each part's arithmetic does not depend on
// which thread runs it, so the result for 1 thread is bit-identical to the result for 2.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "blocks/learn/layers.h"

namespace blocks::learn {

class LstmEngine {
 public:
  // `word_gates` (4H, V): wx * embedding + b for every vocabulary word. `threads` 1 runs both parts
  // on the calling thread; 2 (the most used) keeps one worker thread, which spins briefly after each
  // sequence and then sleeps.
  LstmEngine(const LstmParams<float>& params, const MatF& word_gates, int threads);
  ~LstmEngine();
  LstmEngine(const LstmEngine&) = delete;
  LstmEngine& operator=(const LstmEngine&) = delete;

  // The hidden state (H) after the last of `ids` (non-empty word ids < V). Thread-safe: concurrent
  // callers take turns.
  VecF LastHidden(const std::vector<int>& ids);
  int threads() const { return threads_; }
  static constexpr int kParts = 2;

 private:
  struct Part {
    int first_unit = 0;
    int units = 0;
    MatF wh;     // (4U, H) rows i, f, g, o of this part's U units
    MatF table;  // (4U, V) the same rows of the word-gate table
    VecF gates;  // (4U)
    VecF cell;   // (U)
  };
  // Step t of part p: gates from the word and h_[t % 2]; writes its units of h_[(t + 1) % 2].
  void Step(int p, int t, int id);
  // All steps of part p, waiting for the other part before each step after the first.
  void RunPart(int p);
  void WorkerLoop();

  int hidden_ = 0;
  int vocab_ = 0;
  int threads_ = 1;
  std::vector<Part> parts_;
  VecF h_[2];  // (H) hidden state before / after the current step, alternating
  const std::vector<int>* ids_ = nullptr;
  struct alignas(64) Progress {
    std::atomic<int> steps{0};  // steps this part has completed in the current sequence
  };
  Progress progress_[kParts];
  alignas(64) std::atomic<std::uint64_t> job_{0};  // incremented once per sequence for the worker
  std::atomic<bool> stop_{false};
  std::mutex mutex_;  // one sequence at a time
  std::thread worker_;
};

}  // namespace blocks::learn
