#include "infer/upsample_stream.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include <ATen/Parallel.h>

#include "util/bounded_queue.h"
#include "util/error.h"

namespace tulip {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// The frames read at once (a network call's, or one per thread if that is
// more): their images are made on the network's threads, several at once,
// then their results go to the writer thread.
struct Batch {
  std::vector<size_t> ids;
  std::vector<FrameJob> jobs;
  std::vector<RangeImage> lows;
  std::vector<Image> inputs;
  std::vector<UpsampleResult> results;
};

// The shared state of one stream: stats and callbacks under one lock, the
// first unexpected error of the writer.
struct Shared {
  std::mutex mu;
  StreamStats stats;
  std::exception_ptr error;
  const std::function<void(size_t, const std::string&)>& on_error;

  void fail(size_t i, const std::string& why) {
    std::lock_guard<std::mutex> lock(mu);
    ++stats.failed;
    if (on_error) on_error(i, why);
  }
  void stop(std::exception_ptr e) {
    std::lock_guard<std::mutex> lock(mu);
    if (!error) error = std::move(e);
  }
  void add(double StreamStats::*stage, double s) {
    std::lock_guard<std::mutex> lock(mu);
    stats.*stage += s;
  }
};

// Up to `count` jobs from next, in order; `more` turns false after the last.
Batch gather(const std::function<std::optional<FrameJob>(size_t)>& next, int count, size_t& i, bool& more, Shared& sh) {
  Batch b;
  for (const size_t end = i + size_t(count); more && i < end; ++i) {
    try {
      std::optional<FrameJob> job = next(i);
      if (!job) {
        more = false;
        break;
      }
      b.ids.push_back(i);
      b.jobs.push_back(std::move(*job));
    } catch (const DataError& e) {
      sh.fail(i, e.what());
    }
  }
  return b;
}

// v without the items marked bad, in order.
template <class T>
void drop(std::vector<T>& v, const std::vector<char>& bad) {
  size_t kept = 0;
  for (size_t k = 0; k < v.size(); ++k)
    if (!bad[k]) {
      if (kept != k) v[kept] = std::move(v[k]);
      ++kept;
    }
  v.resize(kept);
}

// f(k) for every frame of b on the network's threads; a frame whose f throws
// a DataError is reported (in order) and dropped from b.
template <class F>
void each_frame(Batch& b, Shared& sh, F f) {
  const size_t n = b.ids.size();
  std::vector<std::string> why(n);
  std::vector<char> bad(n, 0);
  // Frames are taken one at a time, not split in fixed shares: a thread that
  // loses its core to another stage then holds up no more than one frame.
  std::atomic<size_t> next{0};
  at::parallel_for(0, at::get_num_threads(), 1, [&](int64_t, int64_t) {
    for (size_t k; (k = next++) < n;) try {
        f(k);
      } catch (const DataError& e) {
        why[k] = e.what();
        bad[k] = 1;
      }
  });
  if (std::find(bad.begin(), bad.end(), 1) == bad.end()) return;
  for (size_t k = 0; k < n; ++k)
    if (bad[k]) sh.fail(b.ids[k], why[k]);
  drop(b.ids, bad);
  drop(b.lows, bad);
  drop(b.inputs, bad);
  drop(b.results, bad);
}

void read_batch(const Upsampler& up, Batch& b, Shared& sh) {
  const auto t0 = Clock::now();
  b.lows.resize(b.ids.size());
  b.inputs.resize(b.ids.size());
  each_frame(b, sh, [&](size_t k) {
    b.lows[k] = b.jobs[k]();
    b.inputs[k] = up.network_input(b.lows[k]);
  });
  b.jobs.clear();
  sh.add(&StreamStats::read_s, since(t0));
}

void network_batch(Upsampler& up, Batch& b, int batch, Shared& sh) {
  const auto t0 = Clock::now();
  const std::vector<Prediction> preds = up.predict(b.inputs, batch);
  b.inputs.clear();
  sh.add(&StreamStats::network_s, since(t0));
  const auto t1 = Clock::now();
  b.results.resize(b.ids.size());
  each_frame(b, sh, [&](size_t k) { b.results[k] = up.finish(b.lows[k], preds[k]); });
  b.lows.clear();
  sh.add(&StreamStats::write_s, since(t1));
}

void write_stage(const std::function<void(size_t, const UpsampleResult&)>& write,
                 const std::function<void(const StreamStats&)>& progress, Shared& sh, BoundedQueue<Batch>& in,
                 Clock::time_point start) {
  try {
    while (auto b = in.pop()) {
      const auto t0 = Clock::now();
      size_t written = 0;
      for (size_t k = 0; k < b->ids.size(); ++k) {
        try {
          write(b->ids[k], b->results[k]);
          ++written;
        } catch (const DataError& e) {
          sh.fail(b->ids[k], e.what());
        }
      }
      std::lock_guard<std::mutex> lock(sh.mu);
      sh.stats.write_s += since(t0);
      sh.stats.frames += written;
      sh.stats.wall_s = since(start);
      if (progress) progress(sh.stats);
    }
  } catch (...) {
    sh.stop(std::current_exception());
    in.close();  // the network's next push fails: the stream stops
  }
}

void check(const StreamOptions& opt) {
  if (opt.batch < 1) throw UsageError("batch must be >= 1, got " + std::to_string(opt.batch));
  if (opt.depth < 1) throw UsageError("queue depth must be >= 1, got " + std::to_string(opt.depth));
}

}  // namespace

StreamStats upsample_stream(Upsampler& up, size_t frames, const std::function<RangeImage(size_t)>& read,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress, const StreamOptions& opt) {
  return upsample_stream(
      up,
      [&](size_t i) -> std::optional<FrameJob> {
        if (i >= frames) return std::nullopt;
        return FrameJob([&read, i] { return read(i); });
      },
      write, on_error, progress, opt);
}

StreamStats upsample_stream(Upsampler& up, const std::function<std::optional<FrameJob>(size_t)>& next,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress, const StreamOptions& opt) {
  check(opt);
  const auto start = Clock::now();
  Shared sh{{}, {}, nullptr, on_error};
  BoundedQueue<Batch> to_writer(size_t(opt.depth));
  std::thread writer([&] { write_stage(write, progress, sh, to_writer, start); });
  try {
    // At least a frame per thread to read and unproject at once.
    const int take = std::max(opt.batch, at::get_num_threads());
    bool more = true;
    for (size_t i = 0; more;) {
      const auto t0 = Clock::now();
      Batch b = gather(next, take, i, more, sh);
      sh.add(&StreamStats::read_s, since(t0));  // a capture's packets are read here
      read_batch(up, b, sh);
      if (b.ids.empty()) continue;
      network_batch(up, b, opt.batch, sh);
      if (!to_writer.push(std::move(b))) break;
    }
  } catch (...) {
    sh.stop(std::current_exception());
  }
  // Unblock and join the writer whatever happened, then report.
  to_writer.close();
  writer.join();
  if (sh.error) std::rethrow_exception(sh.error);
  sh.stats.wall_s = since(start);
  return sh.stats;
}

StreamStats upsample_capture(Upsampler& up, const std::string& path, const CaptureOptions& capture,
                             const std::function<void(size_t, const UpsampleResult&)>& write,
                             const std::function<void(size_t, const std::string&)>& on_error,
                             const std::function<void(const StreamStats&)>& progress, const StreamOptions& opt,
                             std::map<std::string, size_t>* rows_from) {
  check(opt);
  CaptureOptions o = capture;
  o.image = false;  // the stream places the clouds with the model's profile
  CaptureReader reader(path, o);
  std::mutex rows_mu;
  auto place = [&](const PointCloud& cloud, size_t i) {
    std::string how;
    RangeImage low = up.low_image(cloud, path + " frame " + std::to_string(i), &how);
    if (rows_from) {
      std::lock_guard<std::mutex> lock(rows_mu);  // frames are placed several at once
      ++(*rows_from)[how];
    }
    return low;
  };
  // The packets are read here, in order; each frame's points are made and
  // placed by its job on the network's threads. A capture that cannot be
  // read on ends the stream, and its error is thrown once the frames before
  // it are written.
  std::exception_ptr unreadable;
  const StreamStats st = upsample_stream(
      up,
      [&](size_t i) -> std::optional<FrameJob> {
        std::optional<PendingCaptureFrame> f;
        try {
          f = reader.next();
        } catch (...) {
          unreadable = std::current_exception();
        }
        if (!f) return std::nullopt;
        return FrameJob([&place, make = std::move(f->make), i] { return place(make().cloud, i); });
      },
      write, on_error, progress, opt);
  if (unreadable) std::rethrow_exception(unreadable);
  return st;
}

}  // namespace tulip
