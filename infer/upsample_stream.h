// Many frames through an Upsampler, a batch at a time (at least a frame per
// thread): the network's threads read and project the batch's frames
// (several at once), run the network and unproject, while a writer thread
// behind a bounded queue of `depth` batches writes the one before. On a CPU of few cores this beats a reader thread of
// its own beside the network: every parallel region of the network waits for
// the thread the reader took its core from.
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
  int depth = 2;  // batches queued for the writer
};

struct StreamStats {
  size_t frames = 0, failed = 0;
  double wall_s = 0;
  // Seconds each stage was busy (read + project, network, unproject + write).
  // Reading runs on the calling thread (next) and the network's threads (the
  // jobs), unprojection on the network's threads, writing on the writer's.
  double read_s = 0, network_s = 0, write_s = 0;
};

// read(i) gives frame i's low-res image (Upsampler::read_input / low_image);
// write(i, r) stores its result, in order of i. A DataError from either is
// that frame's failure: on_error(i, message) and the stream goes on; any other
// error stops it and is rethrown here. progress(stats) follows every written
// batch. read is called for several frames at once (on the network's
// threads), write on the writer thread; on_error and progress run under one
// lock.
StreamStats upsample_stream(Upsampler& up, size_t frames, const std::function<RangeImage(size_t)>& read,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress = {},
                            const StreamOptions& opt = {});

// Makes one frame's low-res image; a batch's jobs run at once.
using FrameJob = std::function<RangeImage()>;

// The same for a stream of frames of unknown length (a capture decoded as it
// is read): next(i), called in order on the calling thread, gives the job
// making frame i's low-res image, or nothing after the last.
StreamStats upsample_stream(Upsampler& up, const std::function<std::optional<FrameJob>(size_t)>& next,
                            const std::function<void(size_t, const UpsampleResult&)>& write,
                            const std::function<void(size_t, const std::string&)>& on_error,
                            const std::function<void(const StreamStats&)>& progress = {},
                            const StreamOptions& opt = {});

// A capture's complete frames (lidar/formats/capture.h): a batch's packets
// read on the calling thread (CaptureReader, sequential), then the network's
// threads make each frame's points and place them with up's low-res profile,
// as a folder's files: write(i, r) gets frame i in capture order. rows_from (if given)
// counts how the frames' rows were placed. A capture that cannot be read
// throws its DataError after the frames before the damage were written.
StreamStats upsample_capture(Upsampler& up, const std::string& path, const CaptureOptions& capture,
                             const std::function<void(size_t, const UpsampleResult&)>& write,
                             const std::function<void(size_t, const std::string&)>& on_error,
                             const std::function<void(const StreamStats&)>& progress = {},
                             const StreamOptions& opt = {}, std::map<std::string, size_t>* rows_from = nullptr);

}  // namespace tulip
