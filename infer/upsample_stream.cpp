#include "infer/upsample_stream.h"

#include <chrono>
#include <exception>
#include <mutex>
#include <thread>
#include <utility>
#include <vector>

#include "util/bounded_queue.h"
#include "util/error.h"

namespace tulip {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

struct Batch {
  std::vector<size_t> ids;
  std::vector<RangeImage> lows;
  std::vector<Image> inputs;
  std::vector<Prediction> preds;
};

// The shared state of one stream: stats and callbacks under one lock, the
// first unexpected error of a stage thread.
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
};

void read_stage(const Upsampler& up, int batch, const std::function<std::optional<RangeImage>(size_t)>& next,
                Shared& sh, BoundedQueue<Batch>& out) {
  try {
    bool more = true;
    for (size_t i = 0; more;) {
      const auto t0 = Clock::now();
      Batch b;
      for (const size_t end = i + size_t(batch); more && i < end; ++i) {
        try {
          std::optional<RangeImage> low = next(i);
          if (!low) {
            more = false;
            break;
          }
          b.inputs.push_back(up.network_input(*low));
          b.lows.push_back(std::move(*low));
          b.ids.push_back(i);
        } catch (const DataError& e) {
          sh.fail(i, e.what());
        }
      }
      {
        std::lock_guard<std::mutex> lock(sh.mu);
        sh.stats.read_s += since(t0);
      }
      if (!out.push(std::move(b))) break;
    }
  } catch (...) {
    sh.stop(std::current_exception());
  }
  out.close();
}

void write_stage(const Upsampler& up, const std::function<void(size_t, const UpsampleResult&)>& write,
                 const std::function<void(const StreamStats&)>& progress, Shared& sh, BoundedQueue<Batch>& in,
                 Clock::time_point start) {
  try {
    while (auto b = in.pop()) {
      const auto t0 = Clock::now();
      size_t written = 0;
      for (size_t k = 0; k < b->ids.size(); ++k) {
        try {
          write(b->ids[k], up.finish(b->lows[k], b->preds[k]));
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

// A capture's clouds, decoded on a thread of their own two frames ahead of
// the stream; the thread stops (and is joined) with this object.
class CaptureFeed {
 public:
  CaptureFeed(const std::string& path, const CaptureOptions& opt)
      : thread_([this, path, opt] {
          try {
            read_capture(path, opt, [&](CaptureFrame& f) { return clouds_.push(std::move(f.cloud)); });
          } catch (...) {
            error_ = std::current_exception();
          }
          clouds_.close();
        }) {}
  ~CaptureFeed() { stop(); }
  std::optional<PointCloud> next() { return clouds_.pop(); }
  // After the last frame: what the decoder failed with, if anything.
  void finish() {
    stop();
    if (error_) std::rethrow_exception(error_);
  }

 private:
  void stop() {
    clouds_.close();  // a decoder still reading sees its next push fail
    if (thread_.joinable()) thread_.join();
  }
  BoundedQueue<PointCloud> clouds_{2};
  std::exception_ptr error_;
  std::thread thread_;  // last: starts once the members it uses exist
};

}  // namespace

StreamStats upsample_stream(Upsampler& up, size_t frames, const std::function<RangeImage(size_t)>& read,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress, const StreamOptions& opt) {
  return upsample_stream(
      up, [&](size_t i) { return i < frames ? std::optional<RangeImage>(read(i)) : std::nullopt; }, write, on_error,
      progress, opt);
}

StreamStats upsample_stream(Upsampler& up, const std::function<std::optional<RangeImage>(size_t)>& next,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress, const StreamOptions& opt) {
  if (opt.batch < 1) throw UsageError("batch must be >= 1, got " + std::to_string(opt.batch));
  if (opt.depth < 1) throw UsageError("queue depth must be >= 1, got " + std::to_string(opt.depth));
  const auto start = Clock::now();
  Shared sh{{}, {}, nullptr, on_error};
  BoundedQueue<Batch> to_network(size_t(opt.depth)), to_writer(size_t(opt.depth));
  std::thread reader([&] { read_stage(up, opt.batch, next, sh, to_network); });
  std::thread writer([&] { write_stage(up, write, progress, sh, to_writer, start); });
  try {
    while (auto b = to_network.pop()) {
      if (b->inputs.empty()) continue;
      const auto t0 = Clock::now();
      b->preds = up.predict(b->inputs, opt.batch);
      b->inputs.clear();
      {
        std::lock_guard<std::mutex> lock(sh.mu);
        sh.stats.network_s += since(t0);
      }
      if (!to_writer.push(std::move(*b))) break;
    }
  } catch (...) {
    sh.stop(std::current_exception());
  }
  // Unblock and join both threads whatever happened, then report.
  to_network.close();
  to_writer.close();
  reader.join();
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
  CaptureOptions o = capture;
  o.image = false;  // the stream places the clouds with the model's profile
  CaptureFeed feed(path, o);
  const StreamStats st = upsample_stream(
      up,
      [&](size_t i) -> std::optional<RangeImage> {
        std::optional<PointCloud> c = feed.next();
        if (!c) return std::nullopt;
        std::string how;
        RangeImage low = up.low_image(*c, path + " frame " + std::to_string(i), &how);
        if (rows_from) ++(*rows_from)[how];  // only the reader thread adds to it
        return low;
      },
      write, on_error, progress, opt);
  feed.finish();
  return st;
}

}  // namespace tulip
