// The models that ship with tulip (models/ of the source tree), found without
// a path from the user: `tulip upsample`, `eval` and the Upsampler use the
// profile's shipped model when no checkpoint is given.
#pragma once
#include <string>
#include <vector>

namespace tulip {

struct ShippedModel {
  std::string file;                   // file name in a models folder
  std::vector<std::string> profiles;  // builtin profile names it serves
};

// Every shipped model, whether or not its file is found here.
const std::vector<ShippedModel>& shipped_models();

// Where shipped files are looked for, in order: <exe>/../share/tulip (an
// install), <exe>/.. (a build folder in the source tree), and the source
// tree this library was built from.
std::vector<std::string> shipped_roots();

// Folders searched for models: $TULIP_MODELS, then models/ of each root.
std::vector<std::string> model_search_path();

// A shipped file by its path under a root ("examples/real/kitti_000000.bin"),
// or "" when no root has it.
std::string find_shipped_file(const std::string& relative);

// The shipped checkpoint for a builtin profile name ("kitti", "hdl64"):
// its path, or "" when none ships for the profile or its file is not found.
std::string find_shipped_model(const std::string& profile);

// As find_shipped_model, but a UsageError saying what ships and where it was
// looked for instead of "". `what` names the caller's option ("--checkpoint").
std::string require_shipped_model(const std::string& profile, const std::string& what = "a checkpoint");

// A checkpoint argument: a shipped model's file name (with or without .pth)
// resolves through the search path; anything else is returned as it is.
std::string resolve_checkpoint(const std::string& name_or_path);

}  // namespace tulip
