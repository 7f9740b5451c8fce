#include "infer/kernels/gemm.h"

#include <cstring>
#if defined(__x86_64__)
#include <immintrin.h>
#endif
#include <map>
#include <tuple>
#include <unordered_map>
#include <mutex>
#include <utility>
#include <vector>

#include "util/error.h"

#if TULIP_HAVE_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#else
#include <torch/torch.h>
#endif

namespace tulip::kernels {

void sgemm(int64_t m, int64_t n, int64_t k, const float* x, const float* w, float beta, float* out) {
#if TULIP_HAVE_DNNL
  // oneDNN's AVX-512 kernels ran this engine's shapes (512 x 96 @ 96 x 288 ...)
  // at 2.1x OpenBLAS's speed on the 2-core development machine.
  if (dnnl_sgemm('N', 'N', m, n, k, 1.0f, x, k, w, n, beta, out, n) != dnnl_success)
    throw DataError("fast inference: oneDNN sgemm failed");
#else
  auto opts = torch::TensorOptions().dtype(torch::kFloat);
  auto xt = torch::from_blob(const_cast<float*>(x), {m, k}, opts);
  auto wt = torch::from_blob(const_cast<float*>(w), {k, n}, opts);
  auto ot = torch::from_blob(out, {m, n}, opts);
  if (beta == 0)
    at::mm_out(ot, xt, wt);
  else
    ot.addmm_(xt, wt);
#endif
}

namespace {

// Round to nearest even on the upper 16 bits; a NaN keeps its sign and
// becomes a quiet NaN (rounding could carry it into infinity).
inline uint16_t round_bf16(float f) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  const uint32_t rounded = (u + 0x7fffu + ((u >> 16) & 1u)) >> 16;
  const bool nan = (u & 0x7fffffffu) > 0x7f800000u;
  return static_cast<uint16_t>(nan ? ((u >> 16) | 0x40u) : rounded);
}

}  // namespace

#if defined(__x86_64__)
// vcvtneps2bf16 rounds to nearest even too (denormals flush to zero).
__attribute__((target("avx512f,avx512vl,avx512bf16"))) void to_bf16_avx512(const float* src, uint16_t* dst,
                                                                          int64_t n) {
  int64_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m256bh b = _mm512_cvtneps_pbh(_mm512_loadu_ps(src + i));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + i), reinterpret_cast<const __m256i&>(b));
  }
  for (; i < n; ++i) dst[i] = round_bf16(src[i]);
}
#endif

void to_bf16(const float* src, uint16_t* dst, int64_t n) {
#if defined(__x86_64__)
  static const bool native = __builtin_cpu_supports("avx512bf16");
  if (native) return to_bf16_avx512(src, dst, n);
#endif
  for (int64_t i = 0; i < n; ++i) dst[i] = round_bf16(src[i]);
}

float bf16_to_float(uint16_t b) {
  const uint32_t u = static_cast<uint32_t>(b) << 16;
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}

#if TULIP_HAVE_DNNL

namespace {

dnnl::engine& cpu_engine() {
  static dnnl::engine e(dnnl::engine::kind::cpu, 0);
  return e;
}

using dt = dnnl::memory::data_type;
using tag = dnnl::memory::format_tag;

}  // namespace

// oneDNN's ISA values are bit sets: each includes the ones below it.
bool isa_at_least(dnnl_cpu_isa_t want) {
  const auto isa = static_cast<unsigned>(dnnl::get_effective_cpu_isa());
  return (isa & static_cast<unsigned>(want)) == static_cast<unsigned>(want);
}

// oneDNN's bf16 matmul needs AVX-512 (it emulates bf16 on AVX-512 without it).
bool bf16_supported() { return isa_at_least(dnnl_cpu_isa_avx512_core); }
bool bf16_native() { return isa_at_least(dnnl_cpu_isa_avx512_core_bf16); }

std::string cpu_isa() {
  switch (dnnl::get_effective_cpu_isa()) {
    case dnnl::cpu_isa::sse41: return "sse41";
    case dnnl::cpu_isa::avx: return "avx";
    case dnnl::cpu_isa::avx2: return "avx2";
    case dnnl::cpu_isa::avx512_core: return "avx512_core";
    case dnnl::cpu_isa::avx512_core_vnni: return "avx512_core_vnni";
    case dnnl::cpu_isa::avx512_core_bf16: return "avx512_core_bf16";
    case dnnl::cpu_isa::avx512_core_amx: return "avx512_core_amx";
    default: return "other";
  }
}

// One matmul primitive per (rows, epilogue, output type), each with the
// weights in the layout it asked for (a plain K x N layout would be
// re-packed on every call). The weights are packed once, straight from
// fp32, in the layout a product of kTypicalRows asks for; a plan that asks
// for another gets a reordered copy of that. The scratchpad is the caller's
// (per thread), so concurrent calls share nothing mutable.
struct Bf16Matrix::Impl {
  struct Plan {
    dnnl::matmul prim;
    dnnl::memory::desc src, dst, bias, scratch;
    dnnl::memory weights;
  };
  using Key = std::tuple<int64_t, bool, bool, bool, bool>;  // m, bias, gelu, accumulate, bf16 out
  static constexpr int64_t kTypicalRows = 512;  // the engines' chunks of rows
  std::vector<dnnl::memory> packed;  // packed.front(): from fp32
  std::mutex mu;
  std::map<Key, Plan> plans;

  static dnnl::memory reordered(dnnl::memory from, const dnnl::memory::desc& want) {
    dnnl::memory out(want, cpu_engine());
    dnnl::stream s(cpu_engine());
    dnnl::reorder(from, out).execute(s, from, out);
    s.wait();
    return out;
  }

  // oneDNN's reorder rounds to nearest even, as to_bf16 does.
  void pack(const float* w, int64_t k, int64_t n, WeightLayout layout) {
    const tag stored = layout == WeightLayout::k_by_n ? tag::ab : tag::ba;
    dnnl::memory plain({{k, n}, dt::f32, stored}, cpu_engine(), const_cast<float*>(w));
    const auto pd = primitive(kTypicalRows, k, n, Bf16Epilogue{}, false);
    packed.push_back(reordered(plain, pd.weights_desc()));
  }

  dnnl::memory packed_weights(const dnnl::memory::desc& want) {
    for (const auto& m : packed)
      if (m.get_desc() == want) return m;
    packed.push_back(reordered(packed.front(), want));
    return packed.back();
  }

  static dnnl::primitive_attr attributes(const Bf16Epilogue& e) {
    dnnl::primitive_attr attr;
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    dnnl::post_ops ops;
    if (e.gelu) ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_gelu_erf, 0.f, 0.f);
    if (e.accumulate) ops.append_sum(1.0f);
    attr.set_post_ops(ops);
    return attr;
  }

  static dnnl::matmul::primitive_desc primitive(int64_t m, int64_t k, int64_t n, const Bf16Epilogue& e,
                                                bool bf16_out) {
    const dnnl::memory::desc src({m, k}, dt::bf16, tag::ab), dst({m, n}, bf16_out ? dt::bf16 : dt::f32, tag::ab),
        wany({k, n}, dt::bf16, tag::any), bias({1, n}, dt::f32, tag::ab);
    try {
      const auto d = e.bias ? dnnl::matmul::desc(src, wany, bias, dst) : dnnl::matmul::desc(src, wany, dst);
      return dnnl::matmul::primitive_desc(d, attributes(e), cpu_engine());
    } catch (const dnnl::error& err) {
      throw DataError("fast inference: oneDNN has no bf16 matmul for " + std::to_string(m) + " x " +
                      std::to_string(k) + " x " + std::to_string(n) + " on " + cpu_isa() + ": " + err.what());
    }
  }

  const Plan& plan(int64_t m, int64_t k, int64_t n, const Bf16Epilogue& e, bool bf16_out) {
    std::lock_guard<std::mutex> lock(mu);
    const Key key{m, e.bias != nullptr, e.gelu, e.accumulate, bf16_out};
    auto it = plans.find(key);
    if (it != plans.end()) return it->second;
    const auto pd = primitive(m, k, n, e, bf16_out);
    Plan p{dnnl::matmul(pd), pd.src_desc(), pd.dst_desc(), e.bias ? pd.bias_desc() : dnnl::memory::desc(),
           pd.scratchpad_desc(), packed_weights(pd.weights_desc())};
    return plans.emplace(key, std::move(p)).first->second;
  }
};

Bf16Matrix::Bf16Matrix(const float* w, int64_t k, int64_t n, WeightLayout layout)
    : k_(k), n_(n), impl_(std::make_unique<Impl>()) {
  if (!bf16_supported())
    throw UsageError("bf16 inference needs a CPU with AVX-512 (oneDNN dispatches to " + cpu_isa() +
                     "); use precision fp32");
  impl_->pack(w, k, n, layout);
}

Bf16Matrix::~Bf16Matrix() = default;

void Bf16Matrix::run(int64_t m, const uint16_t* x, void* out, bool bf16_out, const Bf16Epilogue& e) const {
  if (m <= 0) return;
  if (e.accumulate && bf16_out) throw UsageError("bf16 product: accumulating needs an fp32 output");
  const Impl::Plan& p = impl_->plan(m, k_, n_, e, bf16_out);
  thread_local std::vector<uint8_t> scratch;
  thread_local dnnl::stream stream(cpu_engine());
  scratch.resize(std::max<size_t>(1, p.scratch.get_size()));
  dnnl::memory src(p.src, cpu_engine(), const_cast<uint16_t*>(x)), dst(p.dst, cpu_engine(), out),
      pad(p.scratch, cpu_engine(), scratch.data());
  std::unordered_map<int, dnnl::memory> args{
      {DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, p.weights}, {DNNL_ARG_DST, dst}, {DNNL_ARG_SCRATCHPAD, pad}};
  if (e.bias) args.emplace(DNNL_ARG_BIAS, dnnl::memory(p.bias, cpu_engine(), const_cast<float*>(e.bias)));
  p.prim.execute(stream, args);
  stream.wait();
}

void Bf16Matrix::multiply(int64_t m, const uint16_t* x, float* out, const Bf16Epilogue& e) const {
  run(m, x, out, false, e);
}

void Bf16Matrix::multiply(int64_t m, const uint16_t* x, uint16_t* out, const Bf16Epilogue& e) const {
  run(m, x, out, true, e);
}

void Bf16Matrix::multiply(int64_t m, const float* x, float* out, float beta) const {
  if (m <= 0) return;
  thread_local std::vector<uint16_t> xb;
  xb.resize(static_cast<size_t>(m * k_));
  to_bf16(x, xb.data(), m * k_);
  Bf16Epilogue e;
  e.accumulate = beta != 0.0f;
  run(m, xb.data(), out, false, e);
}

#else

bool bf16_supported() { return false; }
bool bf16_native() { return false; }
std::string cpu_isa() { return "unknown (built without oneDNN)"; }

struct Bf16Matrix::Impl {};

Bf16Matrix::Bf16Matrix(const float*, int64_t k, int64_t n, WeightLayout) : k_(k), n_(n) {
  throw UsageError("bf16 inference needs a build with oneDNN (TULIP_WITH_DNNL=ON); use precision fp32");
}

Bf16Matrix::~Bf16Matrix() = default;

void Bf16Matrix::multiply(int64_t, const float*, float*, float) const {}
void Bf16Matrix::multiply(int64_t, const uint16_t*, float*, const Bf16Epilogue&) const {}
void Bf16Matrix::multiply(int64_t, const uint16_t*, uint16_t*, const Bf16Epilogue&) const {}
void Bf16Matrix::run(int64_t, const uint16_t*, void*, bool, const Bf16Epilogue&) const {}

#endif

}  // namespace tulip::kernels
