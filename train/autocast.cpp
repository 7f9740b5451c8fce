#include "train/autocast.h"

#include <ATen/autocast_mode.h>
#include <torch/library.h>

namespace tulip {
namespace {

// layer_norm under CPU autocast: normalize in fp32 (its statistics would
// lose most of their digits in bf16) and hand fp32 on; the next linear
// layer's autocast casts it down again.
at::Tensor layer_norm_in_fp32(const at::Tensor& input, at::IntArrayRef shape, const c10::optional<at::Tensor>& weight,
                              const c10::optional<at::Tensor>& bias, double eps, bool cudnn_enable) {
  c10::impl::ExcludeDispatchKeyGuard no_autocast(c10::DispatchKey::AutocastCPU);
  auto fp32 = [](const c10::optional<at::Tensor>& t) -> c10::optional<at::Tensor> {
    if (!t.has_value() || !t->defined()) return t;
    return t->to(at::kFloat);
  };
  return at::layer_norm(input.to(at::kFloat), shape, fp32(weight), fp32(bias), eps, cudnn_enable);
}

TORCH_LIBRARY_IMPL(aten, AutocastCPU, m) { m.impl("layer_norm", TORCH_FN(layer_norm_in_fp32)); }

}  // namespace

AutocastScope::AutocastScope(const torch::Device& device, bool on) {
  if (!on) return;
  if (device.is_cuda()) {
    cuda_ = true;
    at::autocast::set_enabled(true);
    return;
  }
  cpu_ = true;
  cpu_was_ = at::autocast::is_cpu_enabled();
  cpu_dtype_was_ = at::autocast::get_autocast_cpu_dtype();
  at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
  at::autocast::set_cpu_enabled(true);
}

AutocastScope::~AutocastScope() {
  if (!cuda_ && !cpu_) return;
  at::autocast::clear_cache();
  if (cuda_) at::autocast::set_enabled(false);
  if (cpu_) {
    at::autocast::set_cpu_enabled(cpu_was_);
    at::autocast::set_autocast_cpu_dtype(cpu_dtype_was_);
  }
}

}  // namespace tulip
