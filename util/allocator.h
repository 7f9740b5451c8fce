// Process-wide allocator settings for compute-heavy programs.
#pragma once

namespace tulip {

// Keep freed memory in the process instead of returning it to the kernel.
// A training step or MC pass frees and re-allocates the same large tensors
// every time; with glibc's defaults they are unmapped (or trimmed) and then
// page-faulted back in, which took ~40% of a small network's training step
// here. Call once at program start; the CLI does. Returns false where the
// C library does not take the settings (nothing changes then).
bool keep_freed_memory();

}  // namespace tulip
