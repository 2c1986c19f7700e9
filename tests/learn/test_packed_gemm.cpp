// PackedLhs must give every bit of Eigen's own product, at the shapes the LSTMs use and at odd
// ones, for each column count (the blocking depends on it), reusing one packing across calls.
#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "blocks/learn/tensor.h"
#include "packed_gemm.h"

namespace blocks::learn {
namespace test_packed_gemm {

template <typename T>
Mat<T> RandomMat(Eigen::Index rows, Eigen::Index cols, Rng* rng) {
  Mat<T> m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<T>(rng->Uniform() * 2.0 - 1.0);
  return m;
}

// The first element whose bits differ, or -1.
template <typename T>
Eigen::Index FirstDifference(const Mat<T>& a, const Mat<T>& b) {
  for (Eigen::Index i = 0; i < a.size(); ++i)
    if (std::memcmp(&a.data()[i], &b.data()[i], sizeof(T)) != 0) return i;
  return -1;
}

template <typename T>
void CheckShapes() {
  Rng rng(7);
  const std::pair<Eigen::Index, Eigen::Index> shapes[] = {{1024, 256}, {2048, 512}, {1024, 300}, {200, 50}, {97, 33}, {12, 5}};
  for (const auto& [m, k] : shapes) {
    const Mat<T> a = RandomMat<T>(m, k, &rng);
    const Mat<T> x_all = RandomMat<T>(k, 40, &rng);  // the columns of all steps, as the LSTM keeps them
    const Mat<T> x_all_t = RandomMat<T>(m, 40, &rng);  // columns for A^T
    PackedLhs<T> packed(a), packed_t(a, /*transposed=*/true);
    for (Eigen::Index n = 1; n <= 17; ++n) {
      {
        const Mat<T> y0 = RandomMat<T>(m, n, &rng);
        Mat<T> want = y0, got = y0;
        want.noalias() += a * x_all.middleCols(3, n);
        packed.AddProduct(x_all.middleCols(3, n), got);
        const Eigen::Index at = FirstDifference(want, got);
        EXPECT_EQ(at, -1) << "A (" << m << ", " << k << ") times " << n << " columns: element " << at << " is "
                          << (at >= 0 ? got.data()[at] : T(0)) << ", Eigen's " << (at >= 0 ? want.data()[at] : T(0));
      }
      {
        // The transposed view, as the LSTM's backward pass multiplies by W_h^T.
        const Mat<T> y0 = RandomMat<T>(k, n, &rng);
        Mat<T> want = y0, got = y0;
        want.noalias() += a.transpose() * x_all_t.middleCols(3, n);
        packed_t.AddProduct(x_all_t.middleCols(3, n), got);
        const Eigen::Index at = FirstDifference(want, got);
        EXPECT_EQ(at, -1) << "A^T (" << k << ", " << m << ") times " << n << " columns: element " << at << " is "
                          << (at >= 0 ? got.data()[at] : T(0)) << ", Eigen's " << (at >= 0 ? want.data()[at] : T(0));
      }
    }
  }
}

TEST(PackedGemm, BitIdenticalToEigenFloat) { CheckShapes<float>(); }
TEST(PackedGemm, BitIdenticalToEigenDouble) { CheckShapes<double>(); }

TEST(PackedGemm, WrongShapesAreRefused) {
  const MatF a = MatF::Ones(8, 4);
  PackedLhs<float> packed(a);
  MatF x = MatF::Ones(5, 3), y = MatF::Zero(8, 3);
  EXPECT_THROW(packed.AddProduct(x, y), std::exception);
  PackedLhs<float> packed_t(a, /*transposed=*/true);  // (4, 8): an (8, 3) right operand fits the untransposed one only
  MatF x_t = MatF::Ones(4, 3), y_t = MatF::Zero(4, 3);
  EXPECT_THROW(packed_t.AddProduct(x_t, y_t), std::exception);
}

}  // namespace test_packed_gemm
}  // namespace blocks::learn
