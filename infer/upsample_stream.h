// Many frames through an Upsampler with the stages overlapped: a reader
// thread (read, project, normalize), the network on the calling thread, and
// a writer thread (clip, restore rows, unproject, write), joined by bounded
// queues of `depth` batches, so frames/s approaches the network's own rate.
//
//   StreamStats s = upsample_stream(up, files.size(),
//       [&](size_t i) { return up.read_input(files[i]); },
//       [&](size_t i, const UpsampleResult& r) { write_scan(outs[i], r.cloud); },
//       [&](size_t i, const std::string& why) { std::cerr << why << "\n"; });
#pragma once
#include <cstddef>
#include <functional>
#include <map>
#include <optional>
#include <string>

#include "infer/upsampler.h"
#include "lidar/formats/capture.h"

namespace tulip {

struct StreamOptions {
  int batch = 8;  // frames per network call (without MC)
  int depth = 2;  // batches queued before the network and after it
};

struct StreamStats {
  size_t frames = 0, failed = 0;
  double wall_s = 0;
  // Seconds each stage was busy (read + project, network, unproject + write).
  double read_s = 0, network_s = 0, write_s = 0;
};

// read(i) gives frame i's low-res image (Upsampler::read_input / low_image);
// write(i, r) stores its result, in order of i. A DataError from either is
// that frame's failure: on_error(i, message) and the stream goes on; any other
// error stops it and is rethrown here. progress(stats) follows every written
// batch. read runs on the reader thread and write on the writer thread (so
// the two run at the same time); on_error and progress run under one lock.
StreamStats upsample_stream(Upsampler& up, size_t frames, const std::function<RangeImage(size_t)>& read,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress = {},
                            const StreamOptions& opt = {});

// The same for a stream of frames of unknown length (a capture decoded as it
// is read): next(i) gives frame i's low-res image, or nothing after the last.
StreamStats upsample_stream(Upsampler& up, const std::function<std::optional<RangeImage>(size_t)>& next,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress = {},
                            const StreamOptions& opt = {});

// A capture's complete frames (lidar/formats/capture.h), decoded on a thread
// of their own a couple of frames ahead, each placed with up's low-res
// profile: write(i, r) gets frame i in capture order. rows_from (if given)
// counts how the frames' rows were placed. A capture that cannot be read
// throws its DataError after the frames before the damage were written.
StreamStats upsample_capture(Upsampler& up, const std::string& path, const CaptureOptions& capture,
                             const std::function<void(size_t, const UpsampleResult&)>& write,
                             const std::function<void(size_t, const std::string&)>& on_error,
                             const std::function<void(const StreamStats&)>& progress = {},
                             const StreamOptions& opt = {}, std::map<std::string, size_t>* rows_from = nullptr);

}  // namespace tulip
