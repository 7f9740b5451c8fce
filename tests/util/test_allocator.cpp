#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>

#include "util/allocator.h"
#if defined(__GLIBC__)
#include <malloc.h>
#endif

using namespace tulip;

// Under AddressSanitizer malloc is the sanitizer's, which glibc's knobs do not reach.
#if defined(__GLIBC__) && !defined(__SANITIZE_ADDRESS__)
TEST(Allocator, LargeBlocksComeFromTheHeapAndStayAfterFree) {
  ASSERT_TRUE(keep_freed_memory());
  const size_t n = 8u << 20;  // a mid-size activation: glibc would mmap it by default
  const size_t mapped_before = mallinfo2().hblkhd;
  char* volatile p = static_cast<char*>(std::malloc(n));
  ASSERT_NE(p, nullptr);
  std::memset(p, 1, n);
  EXPECT_EQ(mallinfo2().hblkhd, mapped_before) << "an 8 MiB block was mmap'ed";
  const size_t heap_with_block = mallinfo2().arena;
  std::free(p);
  // Not trimmed back to the kernel: the next step's allocation reuses it.
  EXPECT_EQ(mallinfo2().arena, heap_with_block);
  char* volatile q = static_cast<char*>(std::malloc(n));
  EXPECT_EQ(mallinfo2().arena, heap_with_block);
  std::free(q);
}
#else
TEST(Allocator, OtherAllocatorsAreLeftAlone) { EXPECT_FALSE(keep_freed_memory()); }
#endif
