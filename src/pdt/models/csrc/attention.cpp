// Fused bfloat16 attention backward for the CPU, on AMX tiles through ATen's brgemm.
//
// torch's CPU flash-attention backward reaches only 0.14-0.29 of this machine's bfloat16 matmul
// rate (benchmarks/attention.py); its forward is good and stays (it also returns the log-sum-exp).
// This kernel computes the gradients of softmax(scale q k^T) v in the FlashAttention-2 order, no
// N x N matrix held: for every key/value block j and query block i, the probabilities are
// recomputed from the forward's log-sum-exp, dK_j and dV_j accumulate in small float32 tiles and
// dQ in a float32 buffer. The five products per block pair run on brgemm. Their B operands are
// stored in the VNNI layout AMX wants (pairs of K rows interleaved), written directly by the
// elementwise loop (AVX-512).
//
// Tensors are (B, H, N, D) bfloat16 with unit stride in D and any other strides (the model's q, k,
// v are views of one fused projection); the gradients are (B, H, N, D) views of (B, N, H, D)
// memory, the layout the fused projection's gradient is stacked into. lse is (B, H, N) float32.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <ATen/native/CPUBlas.h>
#include <immintrin.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace {

using at::BFloat16;
namespace cpublas = at::native::cpublas;

#define PDT_TARGET __attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,avx512bf16")))

PDT_TARGET inline __m512 exp512(__m512 x) {
  // exp(x) for x <= ~0: Cody-Waite reduction, degree-6 polynomial, 2^n by scalef.
  x = _mm512_max_ps(x, _mm512_set1_ps(-104.0f));
  const __m512 n = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(n, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(n, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.0f / 720.0f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 120.0f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 24.0f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f / 6.0f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(0.5f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.0f));
  return _mm512_scalef_ps(p, n);
}

PDT_TARGET inline __m256i to_bf16(__m512 a) { return (__m256i)_mm512_cvtneps_pbh(a); }

// Store 16 values of two consecutive K rows, interleaved (VNNI), at dst (32 bf16).
PDT_TARGET inline void store_pair(__m256i a, __m256i b, BFloat16* dst) {
  const __m256i lo = _mm256_unpacklo_epi16(a, b);
  const __m256i hi = _mm256_unpackhi_epi16(a, b);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), _mm256_permute2x128_si256(lo, hi, 0x20));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + 16), _mm256_permute2x128_si256(lo, hi, 0x31));
}

// src: rows x cols row-major bf16 (ld_src); dst: VNNI (rows/2, cols, 2). rows even.
void pack_vnni(const BFloat16* src, int64_t rows, int64_t cols, int64_t ld_src, BFloat16* dst) {
  for (int64_t r = 0; r < rows; r += 2) {
    const BFloat16* a = src + r * ld_src;
    const BFloat16* b = a + ld_src;
    BFloat16* o = dst + r * cols;
    for (int64_t c = 0; c < cols; ++c) {
      o[2 * c] = a[c];
      o[2 * c + 1] = b[c];
    }
  }
}

struct Workspace {
  std::vector<BFloat16> Qp, dOp, QT, dOT, KT, VT, Kp, KTv, VTv, Kv, Pv, dSv, dS;
  std::vector<float> L, Dv, dQacc, S, dP, dKT, dVT;
};

struct Sizes {
  int64_t nq, nk, d, bq, bk, nq_pad, nk_pad;
};

// One head of a (B, H, N, D) tensor: its first row and the stride between rows.
template <typename T>
struct Rows {
  T* p;
  int64_t ld;
  T* row(int64_t r) const { return p + r * ld; }
};

template <typename T>
Rows<T> head_rows(const torch::Tensor& t, int64_t bh) {
  const int64_t b = bh / t.size(1), h = bh % t.size(1);
  return {static_cast<T*>(t.data_ptr()) + b * t.stride(0) + h * t.stride(1), t.stride(2)};
}

// Padded row-major copy of one head (n x d rows into nPad x d).
inline void copy_rows(Rows<const BFloat16> src, int64_t n, int64_t d, BFloat16* dst) {
  for (int64_t r = 0; r < n; ++r) std::copy(src.row(r), src.row(r) + d, dst + r * d);
}

// K^T (or V^T) in VNNI layout, one (d/2, bk, 2) panel per key block: the B operand of q k^T.
inline void pack_transposed_blocks(Rows<const BFloat16> src, int64_t n, int64_t d, int64_t nkp, int64_t bk,
                                   BFloat16* tmp /* d x nkp, zero-filled */, BFloat16* dst) {
  for (int64_t r = 0; r < n; ++r) {
    const BFloat16* row = src.row(r);
    for (int64_t e = 0; e < d; ++e) tmp[e * nkp + r] = row[e];
  }
  for (int64_t j0 = 0; j0 < nkp; j0 += bk) pack_vnni(tmp + j0, d, bk, nkp, dst + j0 * d);
}

// One (batch, head): gradients of softmax(scale * q k^T) v.
PDT_TARGET void head_backward(Rows<const BFloat16> q, Rows<const BFloat16> k, Rows<const BFloat16> v,
                              Rows<const BFloat16> o, Rows<const BFloat16> dout, const float* lse, float scale,
                              const Sizes& s, Rows<BFloat16> dq, Rows<BFloat16> dk, Rows<BFloat16> dv) {
  const int64_t d = s.d, bq = s.bq, bk = s.bk, nqp = s.nq_pad, nkp = s.nk_pad;
  // Padded copies, in per-thread buffers reused across calls (fresh allocations of this size are
  // mapped and zeroed page by page on every call). Padded query rows get lse = +inf
  // (probability 0); padded key columns are zeroed in the elementwise loop.
  thread_local Workspace w;
  const BFloat16 zero(0.f);
  w.Qp.assign(nqp * d, zero);
  w.dOp.assign(nqp * d, zero);
  w.QT.assign(d * nqp, zero);
  w.dOT.assign(d * nqp, zero);
  w.KT.assign(d * nkp, zero);
  w.VT.assign(d * nkp, zero);
  w.Kp.assign(nkp * d, zero);
  w.KTv.resize(d * nkp);
  w.VTv.resize(d * nkp);
  w.Kv.resize(nkp * d);
  w.L.assign(nqp, std::numeric_limits<float>::infinity());
  w.Dv.assign(nqp, 0.f);
  w.dQacc.assign(nqp * d, 0.f);
  w.S.resize(bq * bk);
  w.dP.resize(bq * bk);
  w.dKT.resize(d * bk);
  w.dVT.resize(d * bk);
  w.Pv.resize(bq * bk);
  w.dSv.resize(bq * bk);
  w.dS.resize(bq * bk);
  BFloat16 *Qp = w.Qp.data(), *dOp = w.dOp.data(), *QT = w.QT.data(), *dOT = w.dOT.data();
  BFloat16 *Kp = w.Kp.data(), *KTv = w.KTv.data(), *VTv = w.VTv.data(), *Kv = w.Kv.data();
  BFloat16 *Pv = w.Pv.data(), *dSv = w.dSv.data(), *dS = w.dS.data();
  float *L = w.L.data(), *Dv = w.Dv.data(), *dQacc = w.dQacc.data();
  float *S = w.S.data(), *dP = w.dP.data(), *dKT = w.dKT.data(), *dVT = w.dVT.data();
  pack_transposed_blocks(k, s.nk, d, nkp, bk, w.KT.data(), KTv);
  pack_transposed_blocks(v, s.nk, d, nkp, bk, w.VT.data(), VTv);
  copy_rows(k, s.nk, d, Kp);
  pack_vnni(Kp, nkp, d, d, Kv);
  for (int64_t r = 0; r < s.nq; ++r) {
    const BFloat16 *qr = q.row(r), *gr = dout.row(r), *orow = o.row(r);
    const int64_t blk = r / bq * bq, rr = r - blk;
    float acc = 0.f;
    for (int64_t e = 0; e < d; ++e) {
      Qp[r * d + e] = qr[e];
      dOp[r * d + e] = gr[e];
      QT[blk * d + e * bq + rr] = qr[e];
      dOT[blk * d + e * bq + rr] = gr[e];
      acc += float(gr[e]) * float(orow[e]);
    }
    Dv[r] = acc;
    L[r] = lse[r];
  }

  const __m512 vscale = _mm512_set1_ps(scale);
  for (int64_t j0 = 0; j0 < nkp; j0 += bk) {
    const int64_t kvalid = std::min(bk, s.nk - j0);  // columns past it are padding
    for (int64_t i0 = 0; i0 < nqp; i0 += bq) {
      cpublas::brgemm(bq, bk, d, d, bk, bk, false, Qp + i0 * d, KTv + j0 * d, S);
      cpublas::brgemm(bq, bk, d, d, bk, bk, false, dOp + i0 * d, VTv + j0 * d, dP);
      for (int64_t r = 0; r < bq; r += 2) {
        const __m512 l0 = _mm512_set1_ps(L[i0 + r]), l1 = _mm512_set1_ps(L[i0 + r + 1]);
        const __m512 D0 = _mm512_set1_ps(Dv[i0 + r]), D1 = _mm512_set1_ps(Dv[i0 + r + 1]);
        const float* s0 = S + r * bk;
        const float* s1 = s0 + bk;
        const float* g0 = dP + r * bk;
        const float* g1 = g0 + bk;
        for (int64_t c = 0; c < bk; c += 16) {
          const __mmask16 m = c + 16 <= kvalid ? __mmask16(0xFFFF)
                              : c >= kvalid ? __mmask16(0) : __mmask16((1u << (kvalid - c)) - 1u);
          const __m512 p0 = _mm512_maskz_mov_ps(m, exp512(_mm512_fmsub_ps(_mm512_loadu_ps(s0 + c), vscale, l0)));
          const __m512 p1 = _mm512_maskz_mov_ps(m, exp512(_mm512_fmsub_ps(_mm512_loadu_ps(s1 + c), vscale, l1)));
          const __m512 ds0 = _mm512_mul_ps(p0, _mm512_sub_ps(_mm512_loadu_ps(g0 + c), D0));
          const __m512 ds1 = _mm512_mul_ps(p1, _mm512_sub_ps(_mm512_loadu_ps(g1 + c), D1));
          const __m256i bds0 = to_bf16(ds0), bds1 = to_bf16(ds1);
          store_pair(to_bf16(p0), to_bf16(p1), Pv + r * bk + 2 * c);
          store_pair(bds0, bds1, dSv + r * bk + 2 * c);
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(dS + r * bk + c), bds0);
          _mm256_storeu_si256(reinterpret_cast<__m256i*>(dS + (r + 1) * bk + c), bds1);
        }
      }
      const bool add = i0 > 0;
      cpublas::brgemm(d, bk, bq, bq, bk, bk, add, dOT + i0 * d, Pv, dVT);
      cpublas::brgemm(d, bk, bq, bq, bk, bk, add, QT + i0 * d, dSv, dKT);
      cpublas::brgemm(bq, d, bk, bk, d, d, true, dS, Kv + j0 * d, dQacc + i0 * d);
    }
    for (int64_t c = 0; c < kvalid; ++c)
      for (int64_t e = 0; e < d; ++e) {
        dk.row(j0 + c)[e] = BFloat16(scale * dKT[e * bk + c]);
        dv.row(j0 + c)[e] = BFloat16(dVT[e * bk + c]);
      }
  }
  for (int64_t r = 0; r < s.nq; ++r)
    for (int64_t e = 0; e < d; ++e) dq.row(r)[e] = BFloat16(scale * dQacc[r * d + e]);
  cpublas::brgemm_release();
}

}  // namespace

bool available() {
  return cpublas::could_pack(at::kBFloat16) && __builtin_cpu_supports("avx512bf16");
}

namespace {

void check_inputs(std::initializer_list<torch::Tensor> ts, int64_t block_q, int64_t block_k) {
  TORCH_CHECK(available(), "pdt's fused attention needs AMX bfloat16 (could_pack) on this CPU");
  for (const auto& t : ts) {
    TORCH_CHECK(t.dim() == 4 && t.scalar_type() == at::kBFloat16 && t.stride(3) == 1 && t.device().is_cpu(),
                "pdt's fused attention: inputs must be (B, H, N, D) bfloat16 CPU tensors with unit stride in D");
  }
  TORCH_CHECK(block_q % 2 == 0 && block_k % 16 == 0 && block_q > 0 && block_k > 0, "bad block sizes");
}

// (B, H, N, D) view of fresh (B, N, H, D) memory.
torch::Tensor heads_view(int64_t B, int64_t H, int64_t N, int64_t D, const torch::Tensor& like) {
  return torch::empty({B, N, H, D}, like.options()).transpose(1, 2);
}

Sizes sizes(int64_t nq, int64_t nk, int64_t d, int64_t bq, int64_t bk) {
  TORCH_CHECK(d % 2 == 0, "head dimension must be even");
  return {nq, nk, d, bq, bk, (nq + bq - 1) / bq * bq, (nk + bk - 1) / bk * bk};
}

}  // namespace

std::vector<torch::Tensor> attention_backward(torch::Tensor q, torch::Tensor k, torch::Tensor v, torch::Tensor out,
                                              torch::Tensor dout, torch::Tensor lse, double scale,
                                              int64_t block_q, int64_t block_k) {
  check_inputs({q, k, v, out, dout}, block_q, block_k);
  TORCH_CHECK(lse.scalar_type() == at::kFloat && lse.is_contiguous(), "lse must be contiguous float32");
  const int64_t B = q.size(0), H = q.size(1), nq = q.size(2), d = q.size(3), nk = k.size(2);
  const Sizes s = sizes(nq, nk, d, block_q, block_k);
  auto dq = heads_view(B, H, nq, d, q), dk = heads_view(B, H, nk, d, k), dv = heads_view(B, H, nk, d, v);
  const float* lp = lse.data_ptr<float>();
  at::parallel_for(0, B * H, 1, [&](int64_t begin, int64_t end) {
    for (int64_t bh = begin; bh < end; ++bh) {
      head_backward(head_rows<const BFloat16>(q, bh), head_rows<const BFloat16>(k, bh),
                    head_rows<const BFloat16>(v, bh), head_rows<const BFloat16>(out, bh),
                    head_rows<const BFloat16>(dout, bh), lp + bh * nq, static_cast<float>(scale), s,
                    head_rows<BFloat16>(dq, bh), head_rows<BFloat16>(dk, bh), head_rows<BFloat16>(dv, bh));
    }
  });
  return {dq, dk, dv};
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("available", &available, "whether this CPU runs the fused kernels (AMX bfloat16)");
  m.def("attention_backward", &attention_backward, "fused bfloat16 attention backward: (dq, dk, dv)");
}
