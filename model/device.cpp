#include "model/device.h"

#include <cstdlib>
#include <thread>

#include "util/error.h"

namespace tulip {

torch::Device parse_device(const std::string& name) {
  if (name == "cpu") return torch::kCPU;
  if (name.rfind("cuda", 0) == 0) {
    if (!torch::cuda::is_available())
      throw UsageError("device '" + name + "' requested but this LibTorch build or machine has no CUDA");
    int index = 0;
    if (name.size() > 4) {
      if (name[4] != ':') throw UsageError("bad device '" + name + "' (use cpu, cuda or cuda:N)");
      try {
        index = std::stoi(name.substr(5));
      } catch (const std::exception&) {
        throw UsageError("bad device '" + name + "' (use cpu, cuda or cuda:N)");
      }
    }
    if (index < 0 || index >= static_cast<int>(torch::cuda::device_count()))
      throw UsageError("device '" + name + "' does not exist (" + std::to_string(torch::cuda::device_count()) +
                       " CUDA devices)");
    return torch::Device(torch::kCUDA, static_cast<c10::DeviceIndex>(index));
  }
  throw UsageError("unknown device '" + name + "' (use cpu, cuda or cuda:N)");
}

void configure_threads(int n, int processes) {
  if (n <= 0) {
    if (const char* env = std::getenv("OMP_NUM_THREADS"); env && std::atoi(env) > 0) return;
    n = std::max(1, int(std::thread::hardware_concurrency()) / std::max(1, processes));
  }
  torch::set_num_threads(n);
}

ScopedThreads::ScopedThreads(int n, int processes) : before_(torch::get_num_threads()) {
  configure_threads(n, processes);
}

ScopedThreads::~ScopedThreads() {
  if (torch::get_num_threads() != before_) torch::set_num_threads(before_);
}

}  // namespace tulip
