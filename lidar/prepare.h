// Building the reference dataset layout (ROOT/train, ROOT/val of H x W x 2
// float32 .npy named %08d.npy) from raw KITTI / DurLAR drives (docs/reference.md, Projections).
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "lidar/formats/capture.h"
#include "lidar/profile.h"
#include "lidar/scan_io.h"

namespace tulip {

// Source scans in output order: train[i] becomes train/%08d.npy with i.
struct PreparePlan {
  std::vector<std::string> train, val;
  ReadOptions read;  // how the sources are read (raw .bin layout)
};

struct KittiPrepareOptions {
  std::string train_list, val_list;  // files of drive names, one a line (optional)
  size_t num_train = 20000, num_val = 2500;  // the paper's KITTI split sizes
  uint64_t seed = 0;
};

// Drives are the folders under `raw` (up to two levels deep, as KITTI raw's
// <date>/<date>_drive_N_sync) holding velodyne_points/data/*.bin. Without
// lists the drives are split by a seeded shuffle in proportion to
// num_train:num_val. Each split's frames are spread over its drives in
// proportion to their length, at least one per drive, drawn seeded.
PreparePlan plan_kitti(const std::string& raw, const KittiPrepareOptions& opt);

// DurLAR_<date>/ouster_points/data/*.bin: the reference's drives 20210716,
// 20211012, 20211208, 20210901 (every 4th frame) -> train, 20211209 (every
// 10th frame) -> val. Drives that are absent are reported through `warn`.
PreparePlan plan_durlar(const std::string& raw, const std::function<void(const std::string&)>& warn = {});

// Any folder of scans (.bin .pcd .ply and .npy points; subfolders too, in
// sorted path order): every `val_every`-th scan (the N-th, 2N-th, ...) goes
// to val, the rest to train; 0 = no val split. Range-image .npy files are not
// scans and are refused.
PreparePlan plan_scans(const std::string& dir, int val_every, const ReadOptions& read = {});

struct PrepareResult {
  size_t frames = 0;
  double seconds = 0;
};

// Projects every planned scan with `profile` and writes the dataset under
// `out`. Splits are built in hidden folders (StagedFolder) and renamed into
// place when all are complete, so a failure, or a stop requested
// (util/stop_signal.h: Interrupted), leaves no partial dataset. An existing
// train/ or val/ is replaced only with `force`. progress(done, total) is
// called from worker threads under a lock.
PrepareResult build_dataset(const PreparePlan& plan, const SensorProfile& profile, const std::string& out, int threads,
                            bool force, const std::function<void(size_t, size_t)>& progress = {});

// The complete frames of a sensor capture, projected with `profile` and
// split as plan_scans does. Nothing is left behind on an error, a stop
// requested, or when the capture has no complete frame.
PrepareResult build_dataset_from_capture(const std::string& pcap, const CaptureOptions& capture,
                                         const SensorProfile& profile, const std::string& out, int val_every,
                                         bool force, const std::function<void(size_t, size_t)>& progress = {});

// Frame sampling helpers (exposed for tests): `quota` frames of each drive
// with `sizes[d]` frames, summing to min(total, sum(sizes)).
std::vector<size_t> split_quota(const std::vector<size_t>& sizes, size_t total, uint64_t seed);
// k distinct indices of [0, n), sorted, drawn with a portable seeded RNG.
std::vector<size_t> sample_indices(size_t n, size_t k, uint64_t seed);

}  // namespace tulip
