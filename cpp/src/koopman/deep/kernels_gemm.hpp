#pragma once
// Register-blocked GEMM for the autoencoder's dense layers (detail/deep_kernels.hpp), included by
// kernels_impl.hpp inside each ISA unit's anonymous namespace, so it is compiled once per ISA
// with that unit's Eigen packets (SSE2, AVX2 + FMA or AVX-512).
//
// Why not Eigen's GEMM: at the arm network's shapes (72 × 72 weights, 128–384 samples) Eigen
// re-packs *both* operands on every call and runs its generic blocking logic, which costs about
// as much as the arithmetic; here only op(A) (a weight matrix or a gradient block, m × k) is
// packed, B is read in place, and the k loop of one MR × NR block of C (all of k for the
// forward pass, 64-deep slices for the long-k weight gradient) stays in registers. For the
// grid network's 1616-wide layers the same kernel runs inside a Goto-style blocking (k in
// slices of KC, m in blocks of MC so the packed slice of A stays in L2 while a KC × NR slice
// of B is reused from L1 by every strip of the block).
//
// Micro-kernel: C[MR × NR] += Ã[MR × k] B[k × NR] with MR = 3 packets (24 doubles / 48 floats
// with AVX-512) and NR = 8 columns when the ISA has 32 vector registers (4 otherwise): per k
// three packet loads of Ã and NR broadcasts of B feed 3·NR independent FMAs, so the FMA ports,
// not the loads, are the limit. Results equal a plain dot product up to the order of the
// k-sum within each KC slice (the same round-off class as Eigen's kernel).

#include <Eigen/Core>
#include <algorithm>
#include <cstring>

#include "softkoop/detail/deep_kernels.hpp"

// Internal linkage (anonymous namespace): every ISA unit gets its own copy, which the linker
// must never merge with another unit's (they are compiled for different instruction sets).
namespace softkoop::koopman::deep::kernels {
namespace {
namespace gemm_detail {

using Eigen::Index;

template <class S>
using Packet = typename Eigen::internal::packet_traits<S>::type;
template <class S>
constexpr int kPacket = Eigen::internal::unpacket_traits<Packet<S>>::size;
constexpr int kMrPackets = 3;
#if defined(EIGEN_VECTORIZE_AVX512)
constexpr int kNr = 8;  // 24 accumulators + 3 Ã + 1 broadcast of the 32 zmm registers
#else
constexpr int kNr = 4;  // 12 + 3 + 1 of 16 registers
#endif
template <class S>
constexpr Index kMr = kMrPackets* kPacket<S>;
// Blocking for large operands: the packed Ã slice (MC × KC) fits in L2, a KC × NR slice of B
// (16 KiB in double) in L1.
constexpr Index kKc = 256;
template <class S>
constexpr Index kMc = 20 * kMr<S>;
// k slice of the in-place path (op(A) read from its column-major storage). Its long-k use is
// the weight gradient g xᵀ (k = the batch's samples, 256–1152 for the arm network): whole-k
// strips stream op(A) and op(B) through L2 once per column block, while 64-deep slices keep the
// op(B) slice in L1 across the strips and both slices in L2 (64 was the fastest of the depths
// 24…256 and whole k tried on that product). Only k > 1.5 slices is split, so short
// products (the forward pass, k = a layer width ≤ 72) keep one slice and their rounding.
constexpr Index kKcInPlace = 64;

/// B operand read in place: element (p, j) of op(B) is b[p * sk + j * sj].
template <class S, bool Trans>
struct BView {
  const S* b;
  Index ld;
  const S* at(Index p, Index j) const { return Trans ? b + p * ld + j : b + p + j * ld; }
};

// The first `count` (0 < count < P) entries of a packet, for the rows of C past its last whole
// packet: masked loads / stores where the ISA has them, a bounce buffer otherwise. Loaded
// lanes past `count` are zero.
template <class S>
inline Packet<S> load_partial(const S* src, Index count) {
#if defined(EIGEN_VECTORIZE_AVX512)
  if constexpr (sizeof(S) == 8) {
    return _mm512_maskz_loadu_pd(static_cast<__mmask8>((1u << count) - 1), src);
  } else {
    return _mm512_maskz_loadu_ps(static_cast<__mmask16>((1u << count) - 1), src);
  }
#else
  alignas(64) S tmp[kPacket<S>] = {};
  for (Index r = 0; r < count; ++r) tmp[r] = src[r];
  return Eigen::internal::pload<Packet<S>>(tmp);
#endif
}

template <class S>
inline void store_partial(S* dst, const Packet<S>& v, Index count) {
#if defined(EIGEN_VECTORIZE_AVX512)
  if constexpr (sizeof(S) == 8) {
    _mm512_mask_storeu_pd(dst, static_cast<__mmask8>((1u << count) - 1), v);
  } else {
    _mm512_mask_storeu_ps(dst, static_cast<__mmask16>((1u << count) - 1), v);
  }
#else
  alignas(64) S tmp[kPacket<S>];
  Eigen::internal::pstore(tmp, v);
  for (Index r = 0; r < count; ++r) dst[r] = tmp[r];
#endif
}

// One MR × NR block: acc = Σ_p Ã(:, p) B(p, j); then C = acc (first slice without
// accumulate) or C += acc. `rows` ≤ MR and NRv ≤ NR valid rows / columns of C. The loops over
// MP and NRv are unrolled so that the accumulators live in registers.
template <class S, int MP, int NRv, bool TransB>
inline void micro_kernel(Index kc, const S* __restrict a, Index a_step, const BView<S, TransB>& bv,
                         Index p0, Index j0, S* __restrict c, Index ldc, Index rows,
                         bool add_to_c) {
  namespace ei = Eigen::internal;
  using Pk = Packet<S>;
  constexpr int P = kPacket<S>;
  Pk acc[MP][NRv];
#pragma GCC unroll 8
  for (int i = 0; i < MP; ++i)
#pragma GCC unroll 8
    for (int j = 0; j < NRv; ++j) acc[i][j] = ei::pset1<Pk>(S(0));
  const S* bp = bv.at(p0, j0);
  const Index ld = bv.ld;
  // TransB: op(B)(p, j0 + j) = b[(p0 + p) ld + j0 + j], NR consecutive values per p;
  // otherwise b[p0 + p + (j0 + j) ld], NR columns walked in step.
  const Index b_step = TransB ? ld : 1;
  const Index b_col = TransB ? 1 : ld;
  for (Index p = 0; p < kc; ++p, a += a_step, bp += b_step) {
    Pk av[MP];
#pragma GCC unroll 8
    for (int i = 0; i < MP; ++i) av[i] = ei::ploadu<Pk>(a + i * P);
#pragma GCC unroll 8
    for (int j = 0; j < NRv; ++j) {
      const Pk bj = ei::pset1<Pk>(TransB ? bp[j] : bp[j * b_col]);
#pragma GCC unroll 8
      for (int i = 0; i < MP; ++i) acc[i][j] = ei::pmadd(av[i], bj, acc[i][j]);
    }
  }
  const Index full = rows / P;  // complete packets of valid rows (MP, or MP − 1 and a tail)
  const Index tail = rows - full * P;
#pragma GCC unroll 8
  for (int j = 0; j < NRv; ++j) {
    S* cj = c + j * ldc;
#pragma GCC unroll 8
    for (int i = 0; i < MP; ++i) {
      if (i < full) {
        Pk v = acc[i][j];
        if (add_to_c) v = ei::padd(ei::ploadu<Pk>(cj + i * P), v);
        ei::pstoreu(cj + i * P, v);
      } else if (tail > 0) {  // i == full: the last, partial packet
        Pk v = acc[i][j];
        if (add_to_c) v = ei::padd(load_partial(cj + i * P, tail), v);
        store_partial(cj + i * P, v, tail);
      }
    }
  }
}

template <class S, int MP, bool TransB>
inline void micro_dispatch(Index nr, Index kc, const S* a, Index a_step, const BView<S, TransB>& bv,
                           Index p0, Index j0, S* c, Index ldc, Index rows, bool add_to_c) {
  switch (nr) {
    case 1:
      return micro_kernel<S, MP, 1, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 2:
      return micro_kernel<S, MP, 2, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 3:
      return micro_kernel<S, MP, 3, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 4:
      return micro_kernel<S, MP, 4, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
#if defined(EIGEN_VECTORIZE_AVX512)
    case 5:
      return micro_kernel<S, MP, 5, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 6:
      return micro_kernel<S, MP, 6, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 7:
      return micro_kernel<S, MP, 7, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
    case 8:
      return micro_kernel<S, MP, 8, TransB>(kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
#endif
    default: return;
  }
}

// Packs rows [i0, i0 + mc) × columns [p0, p0 + kc) of op(A) strip by strip: strip s holds, for
// each p, MR consecutive rows (the last strip: its rows rounded up to whole packets,
// zero-padded), so the micro-kernel reads Ã sequentially with aligned packet loads.
template <class S>
void pack_a(bool ta, const S* A, Index lda, Index i0, Index mc, Index p0, Index kc, S* out) {
  using Pk = Packet<S>;
  constexpr Index MR = kMr<S>;
  constexpr Index P = kPacket<S>;
  for (Index s = 0; s < mc; s += MR) {
    const Index rows = std::min(MR, mc - s);
    const Index width = (rows + P - 1) / P * P;  // the last strip keeps only its packets
    const Index full = rows / P;
    S* dst = out + s * kc;
    if (!ta) {
      // op(A)(i, p) = A[i + p lda]: contiguous rows per column, copied packet by packet.
      for (Index p = 0; p < kc; ++p, dst += width) {
        const S* src = A + (i0 + s) + (p0 + p) * lda;
        for (Index i = 0; i < full; ++i)
          Eigen::internal::pstore(dst + i * P, Eigen::internal::ploadu<Pk>(src + i * P));
        for (Index r = full * P; r < width; ++r) dst[r] = r < rows ? src[r] : S(0);
      }
    } else {
      // op(A)(i, p) = A[p + i lda]: row r of the strip is a contiguous run over p. P × P tiles
      // are transposed in registers (P rows loaded as packets over p, stored as packets over
      // r); the weight matrices of the grid network are read from memory here, so this pass
      // must run at memory speed.
      const Index p_full = kc / P * P;
      for (Index r0 = 0; r0 < full * P; r0 += P) {
        const S* src = A + p0 + (i0 + s + r0) * lda;
        for (Index p = 0; p < p_full; p += P) {
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored \
    "-Wignored-attributes"  // alignment attributes of Pk (Eigen's own use)
          Eigen::internal::PacketBlock<Pk, P> tile;
#pragma GCC diagnostic pop
          for (Index q = 0; q < P; ++q)
            tile.packet[q] = Eigen::internal::ploadu<Pk>(src + p + q * lda);
          Eigen::internal::ptranspose(tile);
          for (Index q = 0; q < P; ++q)
            Eigen::internal::pstore(dst + (p + q) * width + r0, tile.packet[q]);
        }
        for (Index r = r0; r < r0 + P; ++r)
          for (Index p = p_full; p < kc; ++p) dst[p * width + r] = src[p + (r - r0) * lda];
      }
      for (Index r = full * P; r < width; ++r) {
        if (r < rows) {
          const S* src = A + p0 + (i0 + s + r) * lda;
          for (Index p = 0; p < kc; ++p) dst[p * width + r] = src[p];
        } else {
          for (Index p = 0; p < kc; ++p) dst[p * width + r] = S(0);
        }
      }
    }
  }
}

template <class S, int Slot>
S* scratch(Index size) {
  // Per-thread buffers (the trainer calls the kernels from its worker threads), aligned for
  // packet loads, grown on demand and kept for the life of the thread. Slot separates buffers
  // that are live at the same time.
  using Buf = Eigen::Matrix<S, Eigen::Dynamic, 1>;
  static thread_local Buf buf;
  if (buf.size() < size) buf.resize(size);
  return buf.data();
}

/// No epilogue: C holds op(A) op(B) (+ C).
struct NoEpilogue {
  template <class S>
  void operator()(S*, Index, Index, Index, Index, Index) const {}
};

/// C (m × n) = op(A) op(B) (+ C if accumulate); column-major, op(B) = Bᵀ if TransB. After the
/// last k slice of each MR × NR block of C is stored, epi(c, ldc, row0, rows, col0, cols) runs
/// on it while it is in L1 (bias + activation of a layer, or the activation derivative).
template <class S, bool TransB, class Epilogue = NoEpilogue>
void gemm_blocked(bool ta, Index m, Index n, Index k, const S* A, Index lda, const S* B, Index ldb,
                  S* C, Index ldc, bool accumulate, const Epilogue& epi = {}) {
  constexpr Index MR = kMr<S>;
  constexpr int P = kPacket<S>;
  const BView<S, TransB> bv{B, ldb};
  if (k == 0) {
    for (Index j = 0; j < n; ++j) {
      if (!accumulate) std::fill(C + j * ldc, C + j * ldc + m, S(0));
      for (Index i0 = 0; i0 < m; i0 += MR)
        epi(C + i0 + j * ldc, ldc, i0, std::min(MR, m - i0), j, Index(1));
    }
    return;
  }
  // Strips of whole packets can be read straight from a column-major A (the weights in the
  // forward pass, the gradient in ∂W = g xᵀ): no packing at all.
  // Above kGemmInPlaceBytes op(A) is packed (and k blocked) even when it could be read in
  // place: the in-place path suits operands that stay in L2 across the column blocks.
  const bool in_place = gemm_reads_a_in_place(ta, m, k, P, sizeof(S));
  const Index kc_block = in_place ? (k > kKcInPlace + kKcInPlace / 2 ? kKcInPlace : k) : kKc;
  const Index mc_block = in_place ? m : kMc<S>;
  S* pa = in_place
              ? nullptr
              : scratch<S, 0>(std::min(mc_block, (m + MR - 1) / MR * MR) * std::min(kc_block, k));
  for (Index p0 = 0; p0 < k; p0 += kc_block) {
    const Index kc = std::min(kc_block, k - p0);
    const bool add_to_c = accumulate || p0 > 0;
    const bool last_slice = p0 + kc == k;
    for (Index i0 = 0; i0 < m; i0 += mc_block) {
      const Index mc = std::min(mc_block, m - i0);
      if (!in_place) pack_a(ta, A, lda, i0, mc, p0, kc, pa);
      for (Index j0 = 0; j0 < n; j0 += kNr) {
        const Index nr = std::min<Index>(kNr, n - j0);
        for (Index s = 0; s < mc; s += MR) {
          const Index rows = std::min(MR, mc - s);
          S* c = C + (i0 + s) + j0 * ldc;
          const S* a = in_place ? A + (i0 + s) + p0 * lda : pa + s * kc;
          const Index packets = (rows + P - 1) / P;
          const Index a_step = in_place ? lda : packets * P;
          // Skip whole packets of padding in the last strip (e.g. m = 18 with 8-wide packets).
          switch (packets) {
            case 1:
              micro_dispatch<S, 1, TransB>(nr, kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
              break;
            case 2:
              micro_dispatch<S, 2, TransB>(nr, kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
              break;
            default:
              micro_dispatch<S, 3, TransB>(nr, kc, a, a_step, bv, p0, j0, c, ldc, rows, add_to_c);
              break;
          }
          if (last_slice) epi(c, ldc, i0 + s, rows, j0, nr);
        }
      }
    }
  }
}

/// Applies v ↦ op(v, x) to a rows × cols block of C (column-major, ldc) packet by packet,
/// where x is the matching block of a second operand (bias broadcast or a matrix). Rows past
/// the last whole packet go through a zero-padded packet too, so every entry is computed by
/// the same packet code whatever the block's position (bitwise reproducible results).
template <class S, class Op, class Second>
inline void apply_block(S* c, Index ldc, Index rows, Index cols, const Op& op, const Second& x) {
  using Pk = Packet<S>;
  constexpr int P = kPacket<S>;
  const Index full = rows / P, tail = rows - full * P;
  for (Index j = 0; j < cols; ++j) {
    S* cj = c + j * ldc;
    for (Index i = 0; i < full; ++i)
      Eigen::internal::pstoreu(cj + i * P,
                               op(Eigen::internal::ploadu<Pk>(cj + i * P), x.packet(i * P, j)));
    if (tail)
      store_partial(cj + full * P,
                    op(load_partial(cj + full * P, tail), x.partial(full * P, j, tail)), tail);
  }
}

}  // namespace gemm_detail
}  // namespace
}  // namespace softkoop::koopman::deep::kernels
