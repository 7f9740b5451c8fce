// The two splits of a dataset, shared by the simulator and the readers.
#pragma once

namespace tulip {

enum class Split { Train, Val };

inline const char* split_name(Split s) { return s == Split::Train ? "train" : "val"; }

}  // namespace tulip
