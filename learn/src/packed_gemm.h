#pragma once
// Y += A X for one A and many X (an LSTM's recurrent weights at every time step), with A packed
// once. Eigen's GEMM re-packs A on every call, which for an (4H, H) matrix times the few columns
// of one step costs about as much as the arithmetic. This class runs Eigen's own sequential GEMM
// loop (GeneralMatrixMatrix.h, Eigen 3.4) with the same blocking, packing routines and kernel, so
// every result bit equals `y.noalias() += a * x` (or `a.transpose() * x`);
// tests/learn/test_packed_gemm.cpp holds it to that.

#include <Eigen/Core>
#include <algorithm>
#include <vector>

#include "blocks/learn/tensor.h"

namespace blocks::learn {

template <typename T>
class PackedLhs {
 public:
  // The left operand is `a` (M, K), or with `transposed` its transpose (K, M), read in place as
  // Eigen reads a transposed view. `a` must outlive the object and stay unchanged.
  explicit PackedLhs(const Mat<T>& a, bool transposed = false) : a_(a), transposed_(transposed) {}

  Eigen::Index rows() const { return transposed_ ? a_.cols() : a_.rows(); }
  Eigen::Index cols() const { return transposed_ ? a_.rows() : a_.cols(); }

  // y (M, N) += lhs (M, K) * x (K, N); x and y column-major blocks with unit inner stride.
  template <typename Rhs, typename Dst>
  void AddProduct(const Rhs& x, Dst&& y) {
    const Eigen::Index m = rows(), k = cols(), n = x.cols();
    BLOCKS_CHECK(x.rows() == k && y.rows() == m && y.cols() == n, "packed product shapes");
    if (m == 0 || k == 0 || n == 0) return;
    // Where Eigen would not run its GEMM (a GEMV for one column, a coefficient loop for tiny
    // sizes), let it do what it does; its GEMV kernel for a transposed view is its own.
    if (n == 1 || m == 1 || k + m + n < EIGEN_GEMM_TO_COEFFBASED_THRESHOLD) {
      if (transposed_) {
        y.noalias() += a_.transpose() * x;
      } else {
        y.noalias() += a_ * x;
      }
      return;
    }
    using namespace Eigen::internal;
    using Index = Eigen::Index;
    using Traits = gebp_traits<T, T>;
    using RhsMapper = const_blas_data_mapper<T, Index, Eigen::ColMajor>;
    using ResMapper = blas_data_mapper<T, Index, Eigen::ColMajor, Eigen::Unaligned, 1>;
    // The blocking Eigen's gemm_blocking_space computes for this product (it depends on n).
    Index kc = k, mc = m, nc = n;
    computeProductBlockingSizes<T, T, 1, Index>(kc, mc, nc, Index(1));
    mc = std::min(m, mc);
    nc = std::min(n, nc);
    const Packing& pk = PackingFor(kc, mc);

    gemm_pack_rhs<T, Index, RhsMapper, Traits::nr, Eigen::ColMajor> pack_rhs;
    gebp_kernel<T, T, Index, ResMapper, Traits::mr, Traits::nr, false, false> gebp;
    const RhsMapper rhs(x.data(), x.outerStride());
    ResMapper res(y.data(), y.outerStride(), 1);
    block_b_.resize(static_cast<size_t>(kc * nc));
    T* block_b = block_b_.data();
    const bool pack_rhs_once = mc != m && kc == k && nc == n;
    size_t panel = 0;
    for (Index i2 = 0; i2 < m; i2 += mc) {
      const Index actual_mc = std::min(i2 + mc, m) - i2;
      for (Index k2 = 0; k2 < k; k2 += kc, ++panel) {
        const Index actual_kc = std::min(k2 + kc, k) - k2;
        const T* block_a = pk.data.data() + pk.offsets[panel];
        for (Index j2 = 0; j2 < n; j2 += nc) {
          const Index actual_nc = std::min(j2 + nc, n) - j2;
          if (!pack_rhs_once || i2 == 0) pack_rhs(block_b, rhs.getSubMapper(k2, j2), actual_kc, actual_nc);
          gebp(res.getSubMapper(i2, j2), block_a, block_b, actual_mc, actual_kc, actual_nc, T(1));
        }
      }
    }
  }

 private:
  using Buffer = std::vector<T, Eigen::aligned_allocator<T>>;
  static constexpr size_t kAlign = EIGEN_MAX_ALIGN_BYTES / sizeof(T) > 0 ? EIGEN_MAX_ALIGN_BYTES / sizeof(T) : 1;  // elements
  struct Packing {
    Eigen::Index kc = 0, mc = 0;
    Buffer data;                  // a's panels, in the order the GEMM loop visits them
    std::vector<size_t> offsets;  // where each panel starts in `data`
  };

  // The left operand packed for blocking (kc, mc), the first time that blocking is asked for.
  const Packing& PackingFor(Eigen::Index kc, Eigen::Index mc) {
    for (const Packing& p : packings_)
      if (p.kc == kc && p.mc == mc) return p;
    Packing p = transposed_ ? Pack<Eigen::RowMajor>(kc, mc) : Pack<Eigen::ColMajor>(kc, mc);
    packings_.push_back(std::move(p));
    return packings_.back();
  }

  // Packs the left operand as Eigen's GEMM does for one stored in `Order` (a transposed view of a
  // column-major matrix is a row-major one over the same memory).
  template <int Order>
  Packing Pack(Eigen::Index kc, Eigen::Index mc) const {
    using namespace Eigen::internal;
    using Index = Eigen::Index;
    using Traits = gebp_traits<T, T>;
    using LhsMapper = const_blas_data_mapper<T, Index, Order>;
    gemm_pack_lhs<T, Index, LhsMapper, Traits::mr, Traits::LhsProgress, typename Traits::LhsPacket4Packing, Order> pack_lhs;
    const Index m = rows(), k = cols();
    const LhsMapper lhs(a_.data(), a_.outerStride());
    Packing p;
    p.kc = kc;
    p.mc = mc;
    const size_t panels = static_cast<size_t>(((m + mc - 1) / mc) * ((k + kc - 1) / kc));
    p.data.resize(static_cast<size_t>(m * k) + panels * kAlign);
    size_t at = 0;
    for (Index i2 = 0; i2 < m; i2 += mc) {
      const Index actual_mc = std::min(i2 + mc, m) - i2;
      for (Index k2 = 0; k2 < k; k2 += kc) {
        const Index actual_kc = std::min(k2 + kc, k) - k2;
        p.offsets.push_back(at);
        pack_lhs(p.data.data() + at, lhs.getSubMapper(i2, k2), actual_kc, actual_mc);
        // Panels start aligned, as the kernel's packet loads of a packed panel require.
        at += (static_cast<size_t>(actual_mc * actual_kc) + kAlign - 1) / kAlign * kAlign;
      }
    }
    return p;
  }

  const Mat<T>& a_;
  bool transposed_;
  std::vector<Packing> packings_;
  Buffer block_b_;
};

}  // namespace blocks::learn
