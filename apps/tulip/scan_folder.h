// A folder of scans as the input of a command that writes a folder of
// results (tulip upsample, tulip convert): which files, where the results
// go, what a failed file prints. No LibTorch here.
#pragma once
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "util/progress.h"

namespace tulip::cli {

// The scans and range images (.bin .pcd .ply .npy .rimg, any case) directly
// in `dir`, sorted; DataError when there are none.
std::vector<std::filesystem::path> scan_files(const std::string& dir);

// `out` for the folder input `in`: UsageError when it is a file or `in`
// itself; created when missing (DataError when it cannot be).
void make_output_folder(const std::string& in, const std::string& out);

// The folder `out` and those above it, made when missing; DataError naming
// it when they cannot be.
void create_output_folder(const std::string& out);

// The folder of a single output file exists (checked before any work):
// DataError naming the file otherwise.
void check_output_file(const std::string& path);

// A result's file name: the input's stem, or its whole name where inputs
// share a stem (a.bin and a.npy give a.bin.ply and a.npy.ply).
class OutputNames {
 public:
  explicit OutputNames(const std::vector<std::filesystem::path>& inputs);
  std::string operator()(const std::filesystem::path& input, const std::string& ext) const;

 private:
  std::map<std::string, int> stems_;
};

// A file that failed: its error on a line of its own, and the run goes on.
void report_skipped(Progress& line, const std::string& why);

}  // namespace tulip::cli
