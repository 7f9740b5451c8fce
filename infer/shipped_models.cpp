#include "infer/shipped_models.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "util/error.h"

#ifndef TULIP_SOURCE_ROOT
#define TULIP_SOURCE_ROOT ""
#endif

namespace fs = std::filesystem;

namespace tulip {
namespace {

fs::path executable_dir() {
  char buf[4096];
  const ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1);
  if (n <= 0) return {};
  return fs::path(std::string(buf, size_t(n))).parent_path();
}

const ShippedModel* model_for(const std::string& profile) {
  for (const ShippedModel& m : shipped_models())
    if (std::find(m.profiles.begin(), m.profiles.end(), profile) != m.profiles.end()) return &m;
  return nullptr;
}

// The first dir/name that is a file, or "".
std::string first_file(const std::vector<std::string>& dirs, const std::string& name) {
  std::error_code ec;
  for (const std::string& dir : dirs) {
    const fs::path p = fs::path(dir) / name;
    if (fs::is_regular_file(p, ec)) return p.string();
  }
  return "";
}

std::string find_file(const std::string& file) { return first_file(model_search_path(), file); }

}  // namespace

const std::vector<ShippedModel>& shipped_models() {
  static const std::vector<ShippedModel> models = {
      {"kitti-sim.pth", {"kitti", "hdl64"}},  // TULIP trained on simulated HDL-64E scans (models/README.md)
  };
  return models;
}

std::vector<std::string> shipped_roots() {
  std::vector<std::string> roots;
  if (const fs::path exe = executable_dir(); !exe.empty()) {
    roots.push_back((exe.parent_path() / "share" / "tulip").string());
    roots.push_back(exe.parent_path().string());
  }
  if (*TULIP_SOURCE_ROOT) roots.push_back(TULIP_SOURCE_ROOT);
  return roots;
}

std::vector<std::string> model_search_path() {
  std::vector<std::string> dirs;
  if (const char* env = std::getenv("TULIP_MODELS"); env && *env) dirs.push_back(env);
  for (const std::string& root : shipped_roots()) dirs.push_back((fs::path(root) / "models").string());
  return dirs;
}

std::string find_shipped_file(const std::string& relative) { return first_file(shipped_roots(), relative); }

std::string find_shipped_model(const std::string& profile) {
  const ShippedModel* m = model_for(profile);
  return m ? find_file(m->file) : "";
}

std::string require_shipped_model(const std::string& profile, const std::string& what) {
  const ShippedModel* m = model_for(profile);
  if (!m) {
    std::string names;
    for (const ShippedModel& s : shipped_models())
      for (const std::string& p : s.profiles) names += (names.empty() ? "" : ", ") + p;
    throw UsageError("no model ships for profile '" + profile + "' (shipped models serve: " + names + "); give " + what);
  }
  const std::string path = find_file(m->file);
  if (path.empty()) {
    std::string dirs;
    for (const std::string& d : model_search_path()) dirs += (dirs.empty() ? "" : ", ") + d;
    throw UsageError("the shipped model " + m->file + " for profile '" + profile + "' is not in " + dirs +
                     " (set TULIP_MODELS to its folder, or give " + what + ")");
  }
  return path;
}

std::string resolve_checkpoint(const std::string& name_or_path) {
  if (name_or_path.find('/') != std::string::npos) return name_or_path;
  std::error_code ec;
  if (fs::exists(name_or_path, ec)) return name_or_path;
  for (const ShippedModel& m : shipped_models()) {
    if (name_or_path != m.file && name_or_path + ".pth" != m.file) continue;
    const std::string path = find_file(m.file);
    if (!path.empty()) return path;
  }
  return name_or_path;
}

}  // namespace tulip
