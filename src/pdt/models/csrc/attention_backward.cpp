// Fused bfloat16 attention backward for the CPU, on AMX tiles through ATen's brgemm.
//
// torch's CPU flash-attention backward reaches only 0.14-0.29 of this machine's bfloat16 matmul
// rate (benchmarks/attention.py). This kernel computes the same gradients in the FlashAttention-2
// order: for every key/value block j and query block i it recomputes the probabilities from the
// forward's log-sum-exp, and accumulates dK_j, dV_j in small float32 tiles and dQ in a float32
// buffer. The five products per block pair run on brgemm; their B operands are stored in the
// VNNI layout AMX wants (pairs of K rows interleaved), written directly by the elementwise loop.
//
// Inputs: q, k, v, out, dout as contiguous (B, H, N, D) bfloat16; lse (B, H, Nq) float32.
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <ATen/native/CPUBlas.h>
#include <immintrin.h>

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

// One (batch, head): gradients of softmax(scale * q k^T) v.
PDT_TARGET void head_backward(const BFloat16* q, const BFloat16* k, const BFloat16* v, const BFloat16* o,
                              const BFloat16* dout, const float* lse, float scale, const Sizes& s,
                              BFloat16* dq, BFloat16* dk, BFloat16* dv) {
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
  BFloat16 *KT = w.KT.data(), *VT = w.VT.data(), *Kp = w.Kp.data();
  BFloat16 *KTv = w.KTv.data(), *VTv = w.VTv.data(), *Kv = w.Kv.data();
  BFloat16 *Pv = w.Pv.data(), *dSv = w.dSv.data(), *dS = w.dS.data();
  float *L = w.L.data(), *Dv = w.Dv.data(), *dQacc = w.dQacc.data();
  float *S = w.S.data(), *dP = w.dP.data(), *dKT = w.dKT.data(), *dVT = w.dVT.data();
  for (int64_t r = 0; r < s.nk; ++r)
    for (int64_t e = 0; e < d; ++e) {
      KT[e * nkp + r] = k[r * d + e];
      VT[e * nkp + r] = v[r * d + e];
      Kp[r * d + e] = k[r * d + e];
    }
  for (int64_t j0 = 0; j0 < nkp; j0 += bk) {
    pack_vnni(KT + j0, d, bk, nkp, KTv + j0 * d);
    pack_vnni(VT + j0, d, bk, nkp, VTv + j0 * d);
  }
  pack_vnni(Kp, nkp, d, d, Kv);
  for (int64_t r = 0; r < s.nq; ++r) {
    float acc = 0.f;
    for (int64_t e = 0; e < d; ++e) {
      const BFloat16 qe = q[r * d + e], ge = dout[r * d + e];
      Qp[r * d + e] = qe;
      dOp[r * d + e] = ge;
      const int64_t blk = r / bq * bq, rr = r - blk;
      QT[blk * d + e * bq + rr] = qe;
      dOT[blk * d + e * bq + rr] = ge;
      acc += float(ge) * float(o[r * d + e]);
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
        dk[(j0 + c) * d + e] = BFloat16(scale * dKT[e * bk + c]);
        dv[(j0 + c) * d + e] = BFloat16(dVT[e * bk + c]);
      }
  }
  for (int64_t r = 0; r < s.nq; ++r)
    for (int64_t e = 0; e < d; ++e) dq[r * d + e] = BFloat16(scale * dQacc[r * d + e]);
  cpublas::brgemm_release();
}

}  // namespace

bool available() {
  return cpublas::could_pack(at::kBFloat16) && __builtin_cpu_supports("avx512bf16");
}

std::vector<torch::Tensor> attention_backward(torch::Tensor q, torch::Tensor k, torch::Tensor v, torch::Tensor out,
                                              torch::Tensor dout, torch::Tensor lse, double scale,
                                              int64_t block_q, int64_t block_k) {
  TORCH_CHECK(available(), "fused attention backward needs AMX bfloat16 (could_pack) on this CPU");
  for (const auto& t : {q, k, v, out, dout}) {
    TORCH_CHECK(t.dim() == 4 && t.scalar_type() == at::kBFloat16 && t.is_contiguous() && t.device().is_cpu(),
                "fused attention backward: inputs must be contiguous (B, H, N, D) bfloat16 CPU tensors");
  }
  TORCH_CHECK(lse.scalar_type() == at::kFloat && lse.is_contiguous(), "lse must be contiguous float32");
  TORCH_CHECK(block_q % 2 == 0 && block_k % 16 == 0 && block_q > 0 && block_k > 0, "bad block sizes");
  const int64_t B = q.size(0), H = q.size(1), nq = q.size(2), d = q.size(3), nk = k.size(2);
  TORCH_CHECK(d % 2 == 0, "head dimension must be even");
  Sizes s{nq, nk, d, block_q, block_k, (nq + block_q - 1) / block_q * block_q, (nk + block_k - 1) / block_k * block_k};
  auto dq = torch::empty_like(q), dk = torch::empty_like(k), dv = torch::empty_like(v);
  const auto* qp = q.data_ptr<BFloat16>();
  const auto* kp = k.data_ptr<BFloat16>();
  const auto* vp = v.data_ptr<BFloat16>();
  const auto* op = out.data_ptr<BFloat16>();
  const auto* gp = dout.data_ptr<BFloat16>();
  const auto* lp = lse.data_ptr<float>();
  auto* dqp = dq.data_ptr<BFloat16>();
  auto* dkp = dk.data_ptr<BFloat16>();
  auto* dvp = dv.data_ptr<BFloat16>();
  at::parallel_for(0, B * H, 1, [&](int64_t begin, int64_t end) {
    for (int64_t bh = begin; bh < end; ++bh) {
      head_backward(qp + bh * nq * d, kp + bh * nk * d, vp + bh * nk * d, op + bh * nq * d, gp + bh * nq * d,
                    lp + bh * nq, static_cast<float>(scale), s, dqp + bh * nq * d, dkp + bh * nk * d,
                    dvp + bh * nk * d);
    }
  });
  return {dq, dk, dv};
}

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("available", &available, "whether this CPU runs the fused kernel (AMX bfloat16)");
  m.def("attention_backward", &attention_backward, "fused bfloat16 attention backward");
}
