#include "infer/upsampler.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "infer/mc_dropout.h"
#include "infer/shipped_models.h"
#include "lidar/prediction.h"
#include "lidar/projection.h"
#include "lidar/rings.h"
#include "lidar/scan_io.h"
#include "model/checkpoint.h"
#include "model/networks.h"
#include "model/device.h"
#include "model/image_tensor.h"
#include "util/error.h"

namespace tulip {
namespace {

std::string shape(int64_t r, int64_t c) { return std::to_string(r) + "x" + std::to_string(c); }

// The first non-finite value of an image, as "row R, column C", or "".
std::string first_non_finite(const std::vector<float>& v, int cols) {
  for (size_t i = 0; i < v.size(); ++i)
    if (!std::isfinite(v[i])) return "row " + std::to_string(i / cols) + ", column " + std::to_string(i % cols);
  return "";
}

// The first point with a non-finite coordinate, or scan.size(): a pass the
// compiler vectorizes (no early exit), the search only where one is found.
size_t first_non_finite(const PointCloud& scan) {
  int all = 1;
  for (const Point& q : scan.points) all &= int(finite_xyz(q));
  if (all) return scan.size();
  return size_t(std::find_if(scan.points.begin(), scan.points.end(), [](const Point& q) { return !finite_xyz(q); }) -
                scan.points.begin());
}

}  // namespace

Upsampler::Upsampler(const UpsamplerOptions& opt) : opt_(opt) {
  // No checkpoint: the profile's shipped model.
  opt_.checkpoint = opt_.checkpoint.empty() ? require_shipped_model(opt_.profile) : resolve_checkpoint(opt_.checkpoint);
  device_ = parse_device(opt_.device);
  const Checkpoint ck = read_checkpoint(opt_.checkpoint);
  NetworkSpec spec = checkpoint_spec(ck, opt_.checkpoint, opt_.config);
  const bool resize = opt_.rows > 0 || opt_.cols > 0;
  if (resize && spec.kind != ModelKind::iln)
    throw UsageError("a " + spec.name() + " model upsamples to the size it was trained for; only ILN takes another output size");
  if (resize) spec.iln.target_img_size = {opt_.rows > 0 ? opt_.rows : spec.high()[0], opt_.cols > 0 ? opt_.cols : spec.high()[1]};
  const int64_t H = spec.high()[0], W = spec.high()[1];
  const std::string sizes = "the model upsamples " + shape(spec.low()[0], spec.low()[1]) + " to " + shape(H, W);
  // The network's width when not the config's: an output width asked for
  // (ILN reads the scan at that width), or the sensor's for a crop-trained one.
  int64_t cols = resize && W != spec.low()[1] ? W : 0;
  try {
    high_ = resolve_profile(opt_.profile, int(H), int(W));
  } catch (const UsageError& e) {
    // A network trained on crops runs at the sensor's width.
    const std::string why = sizes + ", which does not fit profile '" + opt_.profile + "': " + e.what();
    if (!trained_on_crops(ck)) throw file_error(opt_.checkpoint, why);
    try {
      high_ = resolve_profile(opt_.profile, int(H), 0);
    } catch (const UsageError&) {
      throw file_error(opt_.checkpoint, why);
    }
    cols = high_.cols;
  }
  if (high_.rows != H || (cols == 0 && high_.cols != W) || high_.row_stride != 1)
    throw file_error(opt_.checkpoint, sizes + ", but profile '" + opt_.profile + "' is " +
                                          shape(high_.full_rows, high_.cols) + " at full resolution");
  net_ = network_from_checkpoint(ck, spec, opt_.checkpoint, device_, cols);
  init();
}

Upsampler::Upsampler(Network net, const SensorProfile& profile, const UpsamplerOptions& opt)
    : opt_(opt), net_(std::move(net)), high_(profile) {
  device_ = parse_device(opt_.device);
  net_->to(device_);
  net_->eval();
  const Size2 out = net_->output_size();
  if (out[0] != high_.rows || out[1] != high_.cols)
    throw UsageError("the model's output " + shape(out[0], out[1]) + " does not fit profile " + high_.name + " (" +
                     shape(high_.rows, high_.cols) + ")");
  init();
}

void Upsampler::init() {
  const std::string where = opt_.checkpoint.empty() ? std::string("model") : opt_.checkpoint;
  if (auto tulip = std::dynamic_pointer_cast<TulipNetImpl>(net_.ptr())) {
    if (tulip->config().in_chans != 1)
      throw file_error(where, "the model takes " + std::to_string(tulip->config().in_chans) +
                                  " input channels; only range (1) is supported");
    fast_ = std::make_unique<FastTulip>(TulipNet(tulip), opt_.precision);
  } else if (auto iln = std::dynamic_pointer_cast<IlnNetImpl>(net_.ptr())) {
    // bf16 only when asked: its accuracy on ILN has not been measured.
    fast_iln_ = std::make_unique<FastIln>(IlnNet(iln), opt_.precision == Precision::bf16 ? Precision::bf16 : Precision::fp32);
  } else if (auto lidarsr = std::dynamic_pointer_cast<LidarSrNetImpl>(net_.ptr())) {
    // bf16 moved its metrics by < 0.2% (README)
    fast_lidarsr_ = std::make_unique<FastLidarSr>(LidarSrNet(lidarsr), opt_.precision);
  }
  const Size2 in = net_->input_size();
  try {
    factor_ = upsampling_factor(int(in[0]), int(in[1]), high_.rows, high_.cols);
  } catch (const UsageError& e) {
    throw file_error(where, e.what());
  }
  low_ = high_.downsampled(factor_);
  transform_ = reference_transform(high_, factor_, net_->log_transform());
  lambda_ = opt_.threshold >= 0.f ? opt_.threshold : high_.mc_threshold;
  if (opt_.mc_passes < 0) throw UsageError("the number of MC passes must be >= 0, got " + std::to_string(opt_.mc_passes));
  if (opt_.mc_batch < 1) throw UsageError("MC passes per network call must be >= 1, got " + std::to_string(opt_.mc_batch));
}

RangeImage Upsampler::low_image(const PointCloud& scan, const std::string& source, std::string* rows_from) const {
  if (const size_t i = first_non_finite(scan); i < scan.size())
    throw file_error(source, "point " + std::to_string(i) + " of " + std::to_string(scan.size()) +
                                 " has a non-finite coordinate");
  LowResProjection p;
  try {
    p = project_low_res(scan, low_);
  } catch (const DataError& e) {
    throw file_error(source, e.what());
  }
  if (rows_from) *rows_from = p.rows_from;
  return std::move(p.image);
}

RangeImage Upsampler::low_image(const RangeImage& image, const std::string& source) const {
  if (image.cols != low_.cols || (image.rows != low_.rows && image.rows != high_.rows))
    throw file_error(source, "range image is " + shape(image.rows, image.cols) + "; the model takes " +
                                 shape(low_.rows, low_.cols) + " (or a full " + shape(high_.rows, high_.cols) +
                                 " image, whose rows 0, " + std::to_string(factor_) + ", ... are used)");
  std::string bad = first_non_finite(image.range, image.cols);
  if (bad.empty() && !image.intensity.empty()) bad = first_non_finite(image.intensity, image.cols);
  if (!bad.empty()) throw file_error(source, "non-finite value at " + bad);
  if (image.rows == low_.rows) return image;
  RangeImage low(low_.rows, low_.cols);
  for (int r = 0; r < low.rows; ++r)
    for (int c = 0; c < low.cols; ++c) {
      const size_t src = size_t(r) * factor_ * image.cols + c, dst = size_t(r) * low.cols + c;
      low.range[dst] = image.range[src];
      low.intensity[dst] = image.intensity.empty() ? 0.f : image.intensity[src];
    }
  return low;
}

RangeImage Upsampler::read_input(const std::string& path, std::string* rows_from, const ReadOptions& read) const {
  if (is_range_image_file(path)) {
    if (rows_from) *rows_from = "range image";
    return low_image(read_range_image(path), path);
  }
  return low_image(read_scan(path, read), path, rows_from);
}

torch::Tensor Upsampler::run_once(const torch::Tensor& x) {
  if (fast_) return run_network(*fast_, x);
  if (fast_iln_) return fast_iln_->forward(x);
  if (fast_lidarsr_) return fast_lidarsr_->forward(x);
  return run_network(net_, x);
}

std::vector<Prediction> Upsampler::predict(const std::vector<Image>& inputs, int batch) {
  if (batch < 1) throw UsageError("frames per network call must be >= 1, got " + std::to_string(batch));
  const int h = low_.rows, W = low_.cols;
  for (const Image& im : inputs)
    if (im.rows != h || im.cols != W)
      throw UsageError("network input is " + shape(im.rows, im.cols) + ", the model takes " + shape(h, W));
  auto tensor_of = [&](size_t first, size_t n) { return images_to_tensor(&inputs[first], n, device_); };
  std::vector<Prediction> out;
  out.reserve(inputs.size());
  if (opt_.mc_passes == 0) {
    if (fast_) fast_->set_mc(false);
    else net_->set_mc_dropout(false);
    for (size_t first = 0; first < inputs.size(); first += size_t(batch)) {
      const size_t n = std::min(inputs.size() - first, size_t(batch));
      auto x = tensor_of(first, n);
      if (opt_.before_call) opt_.before_call();
      auto pred = to_normalized(run_once(x), net_->log_transform());
      for (size_t i = 0; i < n; ++i) out.push_back({tensor_to_image(pred[int64_t(i)]), Image(), 0});
    }
    return out;
  }
  for (size_t i = 0; i < inputs.size(); ++i) {
    const SeededGenerator seeded(device_, opt_.seed);
    const torch::Tensor x = tensor_of(i, 1);
    const BeforeCall& hook = opt_.before_call;
    McResult mc = fast_           ? mc_dropout(*fast_, x, opt_.mc_passes, opt_.mc_batch, hook)
                  : fast_lidarsr_ ? mc_dropout(*fast_lidarsr_, x, opt_.mc_passes, opt_.mc_batch, hook)
                                  : mc_dropout(net_, x, opt_.mc_passes, opt_.mc_batch, hook);
    auto kept = mc_threshold(mc.mean, mc.sigma, lambda_);
    Prediction p{tensor_to_image(kept), tensor_to_image(mc.sigma), 0};
    p.uncertain = size_t(((mc.mean > 0) & (kept == 0)).sum().item<int64_t>());
    out.push_back(std::move(p));
  }
  return out;
}

UpsampleResult Upsampler::finish(const RangeImage& low, const Prediction& p) const {
  const bool mc = opt_.mc_passes > 0;
  const size_t px = size_t(high_.rows) * high_.cols;
  std::vector<float> clipped = clip_prediction(p.mean.data.data(), high_, mc);
  UpsampleResult r;
  r.uncertain = p.uncertain;
  for (size_t i = 0; i < px; ++i) r.out_of_range += (clipped[i] == 0.f && p.mean.data[i] != 0.f);
  // Metres, then the measured rows (range and intensity) put back exactly.
  r.image = RangeImage(high_.rows, high_.cols);
  for (size_t i = 0; i < px; ++i) r.image.range[i] = clipped[i] * high_.max_range;
  restore_low_rows(r.image.range, low.range.data(), high_, factor_);
  if (!low.intensity.empty()) restore_low_rows(r.image.intensity, low.intensity.data(), high_, factor_);
  if (mc) {
    r.sigma = p.sigma.data;
    for (float& s : r.sigma) s *= high_.max_range;
  }
  r.cloud = returned_points(r.image, high_);
  return r;
}

Image Upsampler::network_input(const RangeImage& low) const {
  if (low.rows != low_.rows || low.cols != low_.cols)
    throw UsageError("upsample() takes " + shape(low_.rows, low_.cols) + " low-res images (see low_image), got " +
                     shape(low.rows, low.cols));
  Image im(low.rows, low.cols);
  im.data = low.range;
  normalize(im, transform_);
  to_network(im, transform_);
  return im;
}

std::vector<UpsampleResult> Upsampler::upsample(const std::vector<RangeImage>& lows, int batch) {
  std::vector<Image> inputs;
  inputs.reserve(lows.size());
  for (const RangeImage& low : lows) inputs.push_back(network_input(low));
  const std::vector<Prediction> preds = predict(inputs, batch);
  std::vector<UpsampleResult> out;
  out.reserve(lows.size());
  for (size_t i = 0; i < lows.size(); ++i) out.push_back(finish(lows[i], preds[i]));
  return out;
}

UpsampleResult Upsampler::upsample(const PointCloud& scan) { return upsample(std::vector<RangeImage>{low_image(scan)})[0]; }

UpsampleResult Upsampler::upsample(const RangeImage& image) {
  return upsample(std::vector<RangeImage>{low_image(image)})[0];
}

}  // namespace tulip
