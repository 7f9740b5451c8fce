// tulip::Upsampler: dense point clouds out of sparse scans, in-process.
//
//   UpsamplerOptions o;
//   o.checkpoint = "run/best.pth";
//   Upsampler up(o);
//   UpsampleResult r = up.upsample(read_scan("000042.bin"));
//   write_scan("dense.ply", r.cloud);
//
// Per scan: project onto the low-res grid (the high-res profile's rows 0, f,
// 2f, ...) with the scan's own rings when it has them (lidar/rings.h:
// project_low_res), normalize as the training data (data/transforms.h), run the
// network (log1p / expm1 per the model's config), optionally Monte-Carlo
// dropout (infer/mc_dropout.h), drop predictions outside the profile's valid
// interval, put the measured rows back exactly, and unproject the returned
// pixels (lidar/prediction.h: the post-processing the metrics score).
#pragma once
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <torch/torch.h>

#include "data/transforms.h"
#include "infer/fast_iln.h"
#include "infer/fast_lidarsr.h"
#include "infer/fast_tulip.h"
#include "lidar/point_cloud.h"
#include "lidar/profile.h"
#include "lidar/scan_io.h"
#include "model/network.h"

namespace tulip {

struct UpsamplerOptions {
  std::string checkpoint;        // .pth (reference or tulip train); empty: the profile's shipped model
  std::string config;            // optional config.json overriding the checkpoint's architecture
  std::string profile = "kitti"; // builtin name or profile .json; sized to the model's output
  std::string device = "cpu";    // cpu | cuda | cuda:N
  int mc_passes = 0;             // 0: one deterministic forward; N >= 1: MC dropout with N passes
  int mc_batch = 8;              // passes per network call
  float threshold = -1.f;        // λ of the MC rule; < 0: the profile's (0.03 kitti/carla, 0.0005 durlar)
  Precision precision = Precision::automatic;  // the network's GEMMs: bf16 where the CPU has it natively (auto);
                                               // ILN: fp32 unless bf16 is asked for; LiDAR-SR: plain fp32
  int rows = 0, cols = 0;        // output size other than the model's (models that answer any size: ILN)
  std::function<void()> before_call;  // optional: runs before each network call, on its thread (a batch
                                     // of frames, of MC passes); what it throws abandons the call and propagates,
                                     // the Upsampler left as it was (the Python bindings raise Ctrl-C from it)
  uint64_t seed = 0;             // MC sampling: each frame's masks are drawn from this seed, so a frame's result
                                 // (for a given mc_batch) does not depend on the frames before it; the program's
                                 // own torch generator is left as it was
};

struct UpsampleResult {
  PointCloud cloud;               // one point per returned pixel of `image`
  RangeImage image;               // high-res prediction (m); measured rows = the input's, with intensity
  std::vector<float> sigma;       // MC σ (m), rows x cols of the network's passes; empty without MC
  size_t uncertain = 0;           // pixels removed by the MC rule
  size_t out_of_range = 0;        // predictions removed as outside the valid interval
};

// A network-space batch's predictions, normalized (range / max_range).
struct Prediction {
  Image mean;   // after the MC rule when MC is on
  Image sigma;  // normalized σ; empty without MC
  size_t uncertain = 0;
};

class Upsampler {
 public:
  // Loads the checkpoint once. DataError naming the checkpoint when its
  // sizes do not fit the profile; UsageError for bad options.
  explicit Upsampler(const UpsamplerOptions& opt);
  // An already built network (tests, programs that train and infer).
  Upsampler(Network net, const SensorProfile& profile, const UpsamplerOptions& opt = {});

  const SensorProfile& high_profile() const { return high_; }
  const SensorProfile& low_profile() const { return low_; }
  int factor() const { return factor_; }
  float threshold() const { return lambda_; }
  const UpsamplerOptions& options() const { return opt_; }
  Network& net() { return net_; }
  // "tulip", "lidarsr" or "iln": the model's kind.
  std::string model_name() const { return kind_name(net_->kind()); }

  // The network's low-res input of a scan: its rings (ring field, or the
  // ring order of a ring-major file) each on the low-res row nearest its elevation,
  // a full scan's rows 0, f, 2f, ..., else the low-res profile's own rows.
  // DataError naming `source` for non-finite points and for ring counts that
  // fit neither grid. `rows_from` (optional) says how rows were placed.
  RangeImage low_image(const PointCloud& scan, const std::string& source = "scan",
                       std::string* rows_from = nullptr) const;
  // A range image (m) as the network's input: low-res images pass, a
  // full-resolution one is reduced to rows 0, f, 2f, ...; other sizes and
  // non-finite values are a DataError naming `source`.
  RangeImage low_image(const RangeImage& image, const std::string& source = "range image") const;
  // A scan or range-image file (lidar/scan_io.h formats, `read` for raw
  // .bin layouts) -> low_image.
  RangeImage read_input(const std::string& path, std::string* rows_from = nullptr, const ReadOptions& read = {}) const;

  UpsampleResult upsample(const PointCloud& scan);
  UpsampleResult upsample(const RangeImage& image);
  // Low-res images (m, as low_image returns): one network call per `batch`
  // frames without MC; per frame, mc_batch passes a call, with MC.
  std::vector<UpsampleResult> upsample(const std::vector<RangeImage>& lows, int batch = 8);

  // The three steps of upsample(), for programs that run them apart
  // (infer/upsample_stream.h): a low-res image (m) as the network's input
  // (h x W, as data's Frame::input), normalized predictions of such inputs,
  // and a prediction with its low-res image as the result. network_input and
  // finish are safe to call from several threads.
  Image network_input(const RangeImage& low) const;
  std::vector<Prediction> predict(const std::vector<Image>& inputs, int batch = 8);
  UpsampleResult finish(const RangeImage& low, const Prediction& p) const;

 private:
  void init();
  torch::Tensor run_once(const torch::Tensor& x);  // one pass without MC, the fastest path there is

  UpsamplerOptions opt_;
  Network net_{nullptr};
  std::unique_ptr<FastTulip> fast_;     // TULIP's inference path (plain fallback on CUDA); null for other kinds
  std::unique_ptr<FastIln> fast_iln_;  // ILN's; null for other kinds
  std::unique_ptr<FastLidarSr> fast_lidarsr_;  // LiDAR-SR's; null for other kinds
  torch::Device device_{torch::kCPU};
  SensorProfile high_, low_;
  Transform transform_;
  int factor_ = 1;
  float lambda_ = 0.f;
};

}  // namespace tulip
