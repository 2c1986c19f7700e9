// What the end-to-end network reads: each block's board features and a batch of examples.
#include "blocks/learn/baseline.h"
#include "blocks/learn/tensor_file.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <stdexcept>
#include "blocks/learn/tokenizer.h"

namespace blocks::learn {

namespace {

// Groups sorted coordinates into lines (rows or columns): values within half a block of the
// line's first member share it. Returns each block's line index and the number of lines.
std::vector<int> Lines(const std::vector<double>& v, int* count) {
  const int n = static_cast<int>(v.size());
  std::vector<int> order(static_cast<size_t>(n)), line(static_cast<size_t>(n), 0);
  for (int k = 0; k < n; ++k) order[static_cast<size_t>(k)] = k;
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return v[static_cast<size_t>(a)] < v[static_cast<size_t>(b)]; });
  int current = -1;
  double start = 0.0;
  for (int k : order) {
    const double x = v[static_cast<size_t>(k)];
    if (current < 0 || x - start >= kBlockSide / 2) {
      ++current;
      start = x;
    }
    line[static_cast<size_t>(k)] = current;
  }
  *count = current + 1;
  return line;
}

// Rows of BlockFeatures that MakeBatch also reads or writes, and the length its x, z and distances
// are measured in.
constexpr int kFeatureX = 0, kFeatureZ = 1, kFeatureTop = 3, kFeatureConstant = 9;
constexpr double kFeatureLength = 0.8;  // m: about the board's half width
}  // namespace

Eigen::MatrixXf BlockFeatures(const World& w, int slots, BlockFeatureSet set) {
  Eigen::MatrixXf f = Eigen::MatrixXf::Zero(BlockFeatureDim(set), slots);
  const int n = w.num_blocks;
  const double s = kBlockSide;
  // Two blocks share a stack when they are within half a block in both x and z.
  auto same_stack = [&](int a, int b) {
    return std::abs(w.xyz(0, a) - w.xyz(0, b)) < s / 2 && std::abs(w.xyz(2, a) - w.xyz(2, b)) < s / 2;
  };
  std::vector<int> stack_of(static_cast<size_t>(n));
  int tallest = 0;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = w.xyz.col(k);
    int above = 0, stack = 0, left = 0, below_z = 0, row = 0, column = 0;
    for (int j = 0; j < n; ++j) {
      if (j == k) continue;
      const Eigen::Vector3d q = w.xyz.col(j);
      if (same_stack(j, k)) {
        ++stack;
        if (q.y() > p.y()) ++above;
      }
      left += q.x() < p.x();
      below_z += q.z() < p.z();
      row += std::abs(q.z() - p.z()) < s / 2;
      column += std::abs(q.x() - p.x()) < s / 2;
    }
    const double denom = std::max(1, n - 1);
    f(kFeatureX, k) = static_cast<float>(p.x() / kFeatureLength);
    f(kFeatureZ, k) = static_cast<float>(p.z() / kFeatureLength);
    f(2, k) = static_cast<float>((p.y() - s / 2) / s);
    f(kFeatureTop, k) = above == 0 ? 1.0f : 0.0f;
    f(4, k) = static_cast<float>((stack + 1) / 5.0);
    f(5, k) = static_cast<float>(left / denom);
    f(6, k) = static_cast<float>(below_z / denom);
    f(7, k) = static_cast<float>(row / 10.0);
    f(8, k) = static_cast<float>(column / 10.0);
    f(kFeatureConstant, k) = 1.0f;
    stack_of[static_cast<size_t>(k)] = stack + 1;
    tallest = std::max(tallest, stack + 1);
  }
  if (set == BlockFeatureSet::kBasic || n == 0) return f;
  // Relational features. Rows are lines of equal z, columns lines of equal x (stacks share both).
  std::vector<double> xs(static_cast<size_t>(n)), zs(static_cast<size_t>(n));
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (int k = 0; k < n; ++k) {
    xs[static_cast<size_t>(k)] = w.xyz(0, k);
    zs[static_cast<size_t>(k)] = w.xyz(2, k);
    centroid += w.xyz.col(k);
  }
  centroid /= n;
  int rows = 0, columns = 0;
  const std::vector<int> row_of = Lines(zs, &rows), column_of = Lines(xs, &columns);
  auto rank = [](int i, int count) { return count > 1 ? static_cast<float>(i) / static_cast<float>(count - 1) : 0.5f; };
  // Each stack counts once along a row or column: through its first block.
  std::vector<int> first_of_stack(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) {
    first_of_stack[static_cast<size_t>(k)] = k;
    for (int j = 0; j < k; ++j)
      if (same_stack(j, k)) {
        first_of_stack[static_cast<size_t>(k)] = j;
        break;
      }
  }
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = w.xyz.col(k);
    const int r = row_of[static_cast<size_t>(k)], c = column_of[static_cast<size_t>(k)];
    // Place along its row (by x) and its column (by z).
    int row_before = 0, row_after = 0, col_before = 0, col_after = 0;
    // Other stacks below and above it along the diagonals x + z (towards the upper right) and x - z
    // (towards the lower right).
    int below_sum = 0, above_sum = 0, below_diff = 0, above_diff = 0;
    bool touch_left = false, touch_right = false, touch_back = false, touch_front = false;
    double nearest = 10.0;
    for (int j = 0; j < n; ++j) {
      if (j == k) continue;
      const Eigen::Vector3d q = w.xyz.col(j);
      const double dx = q.x() - p.x(), dz = q.z() - p.z();
      const bool other_stack = !same_stack(j, k);
      if (other_stack && first_of_stack[static_cast<size_t>(j)] == j) {  // each other stack once
        if (row_of[static_cast<size_t>(j)] == r) (dx < 0 ? row_before : row_after) += 1;
        if (column_of[static_cast<size_t>(j)] == c) (dz < 0 ? col_before : col_after) += 1;
        (q.x() + q.z() - p.x() - p.z() < 0 ? below_sum : above_sum) += 1;
        (q.x() - q.z() - p.x() + p.z() < 0 ? below_diff : above_diff) += 1;
      }
      // Touching: a neighbour next to it within half a block sideways and at most 1.5 blocks away.
      if (std::abs(dz) < s / 2 && std::abs(dx) >= s / 2 && std::abs(dx) < 1.5 * s) (dx < 0 ? touch_left : touch_right) = true;
      if (std::abs(dx) < s / 2 && std::abs(dz) >= s / 2 && std::abs(dz) < 1.5 * s) (dz < 0 ? touch_back : touch_front) = true;
      if (other_stack) nearest = std::min(nearest, std::hypot(dx, dz));
    }
    const int in_row = row_before + row_after, in_col = col_before + col_after;
    f(10, k) = rank(r, rows);                                   // 0 = bottom row (small z), 1 = top row
    f(11, k) = r == 0 ? 1.0f : 0.0f;                            // in the bottom row
    f(12, k) = r == rows - 1 ? 1.0f : 0.0f;                     // in the top row
    f(13, k) = rank(c, columns);                                // 0 = leftmost column, 1 = rightmost
    f(14, k) = c == 0 ? 1.0f : 0.0f;
    f(15, k) = c == columns - 1 ? 1.0f : 0.0f;
    f(16, k) = in_row > 0 ? static_cast<float>(row_before) / static_cast<float>(in_row) : 0.5f;  // place in its row
    f(17, k) = in_row > 0 && row_before == 0 ? 1.0f : 0.0f;     // first (leftmost) of a row of several
    f(18, k) = in_row > 0 && row_after == 0 ? 1.0f : 0.0f;      // last (rightmost) of a row of several
    f(19, k) = in_col > 0 ? static_cast<float>(col_before) / static_cast<float>(in_col) : 0.5f;  // place in its column
    f(20, k) = in_col > 0 && col_before == 0 ? 1.0f : 0.0f;     // lowest of a column of several
    f(21, k) = in_col > 0 && col_after == 0 ? 1.0f : 0.0f;      // highest of a column of several
    f(22, k) = touch_left ? 1.0f : 0.0f;
    f(23, k) = touch_right ? 1.0f : 0.0f;
    f(24, k) = touch_back ? 1.0f : 0.0f;
    f(25, k) = touch_front ? 1.0f : 0.0f;
    f(26, k) = static_cast<float>(std::hypot(p.x(), p.z()) / kFeatureLength);                              // from the board centre
    f(27, k) = static_cast<float>(std::hypot(p.x() - centroid.x(), p.z() - centroid.z()) / kFeatureLength);  // from the blocks' centre
    f(28, k) = static_cast<float>(std::min(nearest, 1.6) / kFeatureLength);                                   // to its nearest other stack
    f(29, k) = stack_of[static_cast<size_t>(k)] == tallest && tallest > 1 ? 1.0f : 0.0f;            // in the tallest stack
    const float others = static_cast<float>(std::max(1, below_sum + above_sum));
    f(30, k) = static_cast<float>(below_sum) / others;
    f(31, k) = above_sum == 0 ? 1.0f : 0.0f;  // the most upper-right stack
    f(32, k) = below_sum == 0 ? 1.0f : 0.0f;  // the most lower-left
    f(33, k) = static_cast<float>(below_diff) / others;
    f(34, k) = above_diff == 0 ? 1.0f : 0.0f;  // the most lower-right
    f(35, k) = below_diff == 0 ? 1.0f : 0.0f;  // the most upper-left
  }
  return f;
}

BaselineBatch<float> MakeBatch(const Vocabulary& vocabulary, const std::vector<const Example*>& examples,
                               Quantity predicts, const BaselineConfig& config) {
  BaselineBatch<float> batch;
  const int slots = config.slots;
  const bool padded = config.absent_slots == AbsentSlots::kBiskPadding;
  const auto nb = static_cast<Eigen::Index>(examples.size());
  if (padded) {
    batch.world.setConstant(3, slots * nb, static_cast<float>(kBiskPaddingCoordinate));
    batch.slot_mask.setOnes(slots, nb);  // no mask: the padding is a point like any other
  } else {
    batch.world.setZero(3, slots * nb);
    batch.slot_mask.setZero(slots, nb);
  }
  batch.gold.resize(3, nb);
  batch.features.setZero(config.FeatureDim(), slots * nb);
  for (Eigen::Index b = 0; b < nb; ++b) {
    const Example& ex = *examples[b];
    auto ids = vocabulary.Encode(Tokenize(ex.instruction));
    if (ids.empty())
      throw std::invalid_argument("empty instruction (task " + ex.task + ", move " + std::to_string(ex.move) + ")");
    batch.tokens.push_back(std::move(ids));
    if (ex.world.num_blocks < 1 || ex.world.num_blocks > slots)
      throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; model has " +
                                  std::to_string(slots) + " slots");
    const Eigen::MatrixXf features = BlockFeatures(ex.world, slots, config.features);
    for (int k = 0; k < ex.world.num_blocks; ++k) {
      batch.world.col(b * slots + k) = ex.world.xyz.col(k).cast<float>();
      batch.slot_mask(k, b) = config.liftable_only && features(kFeatureTop, k) == 0.0f ? 0.0f : 1.0f;
    }
    batch.gold.col(b) = Gold(ex, predicts).cast<float>();
    batch.features.middleCols(b * slots, slots).topRows(features.rows()) = features;
    if (config.source_feature || config.SourceAux()) {  // the slot of the block nearest ex.source (a block)
      Eigen::Index k = 0;
      (ex.world.xyz.leftCols(ex.world.num_blocks).colwise() - ex.source).colwise().squaredNorm().minCoeff(&k);
      if (config.source_feature) batch.features(config.SourceFeatureRow(), b * slots + k) = 1.0f;
      if (config.SourceAux()) batch.source_slot.push_back(static_cast<int>(k));
    }
    if (config.landmarks) {
      if (ex.world.num_blocks + kNumLandmarks > slots)
        throw std::invalid_argument("world has " + std::to_string(ex.world.num_blocks) + " blocks; a model with " +
                                    std::to_string(kNumLandmarks) + " landmarks in " + std::to_string(slots) +
                                    " slots takes at most " + std::to_string(slots - kNumLandmarks));
      for (int j = 0; j < kNumLandmarks; ++j) {
        const Eigen::Index col = b * slots + ex.world.num_blocks + j;
        const float x = static_cast<float>(kLandmarkSpan * (j % 3 - 1)), z = static_cast<float>(kLandmarkSpan * (j / 3 - 1));
        batch.world.col(col) << x, static_cast<float>(kBlockSide / 2), z;
        batch.slot_mask(ex.world.num_blocks + j, b) = 1.0f;
        batch.features(kFeatureX, col) = static_cast<float>(x / kFeatureLength);  // the rest stays 0
        batch.features(kFeatureZ, col) = static_cast<float>(z / kFeatureLength);
        batch.features(kFeatureConstant, col) = 1.0f;
        batch.features(config.LandmarkFeatureRow(), col) = 1.0f;
      }
    }
  }
  return batch;
}

}  // namespace blocks::learn
