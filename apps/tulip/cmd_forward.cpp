// tulip forward: the raw network in eval mode on a B x C x H x W .npy array.
#include <iostream>

#include "apps/tulip/command.h"
#include "apps/tulip/options.h"
#include "apps/tulip/scan_folder.h"
#include "infer/fast_tulip.h"
#include "lidar/npy.h"
#include "model/checkpoint.h"
#include "model/networks.h"
#include "model/device.h"
#include "util/error.h"

namespace cmd_forward {  // named per file: the CLI is a unity build

struct Options {
  std::string checkpoint, config, input, output, device = "cpu";
  int64_t batch = 8;
  tulip::Precision precision = tulip::Precision::automatic;
};

int run(const Options& o) {
  torch::Device device = tulip::parse_device(o.device);
  if (o.batch < 1) throw tulip::UsageError("--batch must be >= 1");
  tulip::cli::check_output_file(o.output);
  tulip::Network net = tulip::load_network(o.checkpoint, o.config, device);
  auto tulip_net = std::dynamic_pointer_cast<tulip::TulipNetImpl>(net.ptr());
  const tulip::Size2 low = net->input_size(), high = net->output_size();
  tulip::NpyArray in = tulip::read_npy(o.input);
  std::vector<int64_t> want = {tulip_net ? tulip_net->config().in_chans : 1, low[0], low[1]};
  if (in.shape.size() != 4 || std::vector<int64_t>(in.shape.begin() + 1, in.shape.end()) != want) {
    std::string got;
    for (auto d : in.shape) got += (got.empty() ? "" : " x ") + std::to_string(d);
    throw tulip::file_error(o.input, "array is " + got + ", the network takes B x " + std::to_string(want[0]) + " x " +
                                         std::to_string(want[1]) + " x " + std::to_string(want[2]) + " float32");
  }
  auto x = torch::from_blob(in.data.data(), {static_cast<int64_t>(in.shape[0]), want[0], want[1], want[2]},
                            torch::kFloat32);
  torch::NoGradGuard no_grad;
  // fp32: the module-by-module network itself; bf16: the fast engine's bf16 GEMMs (CPU, TULIP).
  const tulip::Precision precision =
      device.is_cpu() && tulip_net ? tulip::resolve_precision(o.precision) : tulip::Precision::fp32;
  std::unique_ptr<tulip::FastTulip> fast;
  if (precision == tulip::Precision::bf16) {
    fast = std::make_unique<tulip::FastTulip>(tulip::TulipNet(tulip_net), precision);
  }
  std::vector<torch::Tensor> outs;
  for (int64_t b = 0; b < x.size(0); b += o.batch) {
    auto xb = x.slice(0, b, b + o.batch).to(device);
    outs.push_back((fast ? fast->forward(xb) : net->forward(xb)).to(torch::kCPU));
  }
  auto y = (outs.empty() ? torch::empty({0, 1, high[0], high[1]}) : torch::cat(outs))
               .contiguous();
  std::vector<size_t> shape(y.sizes().begin(), y.sizes().end());
  tulip::write_npy(o.output, y.data_ptr<float>(), shape);
  std::cerr << "wrote " << o.output << " (" << shape[0] << " x 1 x " << shape[2] << " x " << shape[3] << ")\n";
  return 0;
}

tulip::cli::Registrar reg(
    {"forward", "Run the raw network (eval mode) on a B x 1 x H x W float32 .npy array",
     [](CLI::App& app) -> std::function<int()> {
       auto o = std::make_shared<Options>();
       tulip::cli::add_checkpoint(app, o->checkpoint, "")->required();
       tulip::cli::add_config(app, o->config);
       app.add_option("--input", o->input, "B x in_chans x H x W array, H x W = the model's img_size")->required();
       tulip::cli::add_output(app, o->output, "B x 1 x Ht x Wt float32 output (written atomically)")->required();
       tulip::cli::add_device(app, o->device);
       app.add_option("--batch", o->batch, "images per forward pass")->capture_default_str();
       tulip::cli::add_precision(app, o->precision);
       return [o] { return run(*o); };
     }});

}  // namespace cmd_forward
