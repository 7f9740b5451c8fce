#include "train/distributed.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#ifdef TULIP_HAVE_NCCL
#include <torch/csrc/distributed/c10d/ProcessGroupNCCL.hpp>
#endif

#include "util/error.h"

namespace tulip {

namespace {
int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  try {
    return std::stoi(v);
  } catch (const std::exception&) {
    throw UsageError(std::string("environment variable ") + name + "='" + v + "' is not an integer");
  }
}
}  // namespace

DistEnv DistEnv::from_environment() {
  DistEnv e;
  e.world_size = env_int("WORLD_SIZE", 1);
  e.rank = env_int("RANK", 0);
  e.local_rank = env_int("LOCAL_RANK", e.rank);
  if (const char* a = std::getenv("MASTER_ADDR")) e.master_addr = a;
  e.master_port = env_int("MASTER_PORT", 29500);
  if (e.world_size < 1 || e.rank < 0 || e.rank >= e.world_size)
    throw UsageError("bad distributed environment: RANK=" + std::to_string(e.rank) +
                     " WORLD_SIZE=" + std::to_string(e.world_size));
  return e;
}

Distributed::Distributed(const DistEnv& env, const torch::Device& device) : env_(env), device_(device) {
  if (env_.world_size == 1) return;
  c10d::TCPStoreOptions o;
  o.port = static_cast<uint16_t>(env_.master_port);
  o.isServer = env_.rank == 0;
  o.numWorkers = env_.world_size;
  o.waitWorkers = true;
  o.timeout = std::chrono::seconds(120);
  auto store = c10::make_intrusive<c10d::TCPStore>(env_.master_addr, o);
#ifdef TULIP_HAVE_NCCL
  if (device_.is_cuda()) {
    pg_ = c10::make_intrusive<c10d::ProcessGroupNCCL>(store, env_.rank, env_.world_size);
    return;
  }
#endif
  auto opts = c10d::ProcessGroupGloo::Options::create();
  opts->timeout = std::chrono::seconds(300);
  // Loopback for local runs; the master's interface otherwise.
  const bool local = env_.master_addr == "127.0.0.1" || env_.master_addr == "localhost";
  opts->devices.push_back(local ? c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1")
                                : c10d::ProcessGroupGloo::createDefaultDevice());
  pg_ = c10::make_intrusive<c10d::ProcessGroupGloo>(store, env_.rank, env_.world_size, opts);
}

Distributed::~Distributed() = default;

void Distributed::broadcast(const std::vector<torch::Tensor>& tensors) {
  if (!pg_) return;
  for (const auto& t : tensors) {
    std::vector<torch::Tensor> v{t.detach()};
    pg_->broadcast(v)->wait();
  }
}

void Distributed::average(const std::vector<torch::Tensor>& tensors) {
  if (!pg_ || tensors.empty()) return;
  // One flat buffer: one collective instead of one per parameter.
  std::vector<torch::Tensor> flat_parts;
  for (const auto& t : tensors) flat_parts.push_back(t.reshape({-1}));
  std::vector<torch::Tensor> flat{torch::cat(flat_parts)};
  pg_->allreduce(flat)->wait();
  flat[0].div_(env_.world_size);
  int64_t off = 0;
  for (const auto& t : tensors) {
    const int64_t n = t.numel();
    t.copy_(flat[0].narrow(0, off, n).view_as(t));
    off += n;
  }
}

double Distributed::sum(double value) {
  if (!pg_) return value;
  std::vector<torch::Tensor> v{torch::tensor({value}, torch::TensorOptions().dtype(torch::kFloat64).device(device_))};
  pg_->allreduce(v)->wait();
  return v[0].item<double>();
}

void Distributed::barrier() {
  if (pg_) pg_->barrier()->wait();
}

int launch_local_workers(int nproc, const std::vector<std::string>& argv, int master_port) {
  std::vector<pid_t> pids;
  for (int r = 0; r < nproc; ++r) {
    pid_t pid = ::fork();
    if (pid < 0) throw DataError("cannot start worker process");
    if (pid == 0) {
      ::setenv("RANK", std::to_string(r).c_str(), 1);
      ::setenv("LOCAL_RANK", std::to_string(r).c_str(), 1);
      ::setenv("WORLD_SIZE", std::to_string(nproc).c_str(), 1);
      ::setenv("MASTER_ADDR", "127.0.0.1", 1);
      ::setenv("MASTER_PORT", std::to_string(master_port).c_str(), 1);
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
      ::execv("/proc/self/exe", args.data());
      std::perror("execv");
      ::_exit(127);
    }
    pids.push_back(pid);
  }
  int first_bad = 0;
  for (size_t left = pids.size(); left > 0; --left) {
    int status = 0;
    pid_t done = ::wait(&status);
    if (done < 0) break;
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (code != 0 && first_bad == 0) {
      first_bad = code;
      for (pid_t p : pids)
        if (p != done) ::kill(p, SIGTERM);
    }
  }
  return first_bad;
}

}  // namespace tulip
