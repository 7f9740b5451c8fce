#include "apps/tulip/scan_folder.h"

#include <algorithm>
#include <cctype>
#include <cstdio>

#include "util/error.h"

namespace tulip::cli {

namespace fs = std::filesystem;

namespace scan_folder_impl {  // named per file: the CLI is a unity build
// The extension with its dot, lower case.
std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  for (char& c : e) c = char(std::tolower(static_cast<unsigned char>(c)));
  return e;
}
}  // namespace scan_folder_impl

std::vector<fs::path> scan_files(const std::string& dir) {
  static const std::vector<std::string> kInputs = {".bin", ".pcd", ".ply", ".npy", ".rimg"};
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string ext = scan_folder_impl::lower_extension(e.path());
    if (e.is_regular_file() && std::find(kInputs.begin(), kInputs.end(), ext) != kInputs.end())
      files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) throw file_error(dir, "no scan or range-image files (.bin, .pcd, .ply, .npy, .rimg)");
  return files;
}

void make_output_folder(const std::string& in, const std::string& out) {
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec))
    throw UsageError("--input is a folder, so --out must be one; " + out + " is a file");
  if (fs::exists(out, ec) && fs::equivalent(in, out, ec)) throw UsageError("--out must differ from the input folder " + in);
  create_output_folder(out);
}

void create_output_folder(const std::string& out) {
  std::error_code ec, is_dir_ec;
  fs::create_directories(out, ec);
  if (!ec && fs::is_directory(out, is_dir_ec)) return;
  throw file_error(out, "cannot create the output folder" + (ec ? ": " + ec.message() : std::string()));
}

void check_output_file(const std::string& path) {
  const fs::path dir = fs::path(path).parent_path();
  std::error_code ec;
  if (dir.empty() || fs::is_directory(dir, ec)) return;
  throw file_error(path, fs::exists(dir, ec) ? dir.string() + " is not a folder" : "its folder " + dir.string() + " does not exist");
}

OutputNames::OutputNames(const std::vector<fs::path>& inputs) {
  for (const auto& f : inputs) ++stems_[f.stem().string()];
}

std::string OutputNames::operator()(const fs::path& input, const std::string& ext) const {
  const auto it = stems_.find(input.stem().string());
  const bool shared = it != stems_.end() && it->second > 1;
  return (shared ? input.filename().string() : input.stem().string()) + "." + ext;
}

void report_skipped(Progress& line, const std::string& why) {
  line.finish();
  std::fprintf(stderr, "error: %s (skipped)\n", why.c_str());
}

}  // namespace tulip::cli
