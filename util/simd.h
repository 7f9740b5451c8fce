// TULIP_CLONES before a function: GCC compiles it per x86-64 feature level
// (v4: AVX-512; v3: AVX2 and FMA; the baseline) and the loader picks the
// clone by the features the CPU reports. Not `arch=<cpu>` clones: those test
// the CPU's model, so every AMD CPU ran the baseline. A clone's loops
// vectorize only over always-inlined callees. Other compilers and targets
// get the one plain function.
#pragma once

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define TULIP_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define TULIP_CLONES
#endif
