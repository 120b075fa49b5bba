#pragma once
// Tests that the sanitizer suite leaves to the Release suite. CI runs both suites; a test marked
// here takes minutes under AddressSanitizer and its code is also run, on smaller inputs, by
// other tests of the sanitizer suite. Each use says which.
#include <gtest/gtest.h>

#if defined(__SANITIZE_ADDRESS__)
#define ORTHOSIM_RELEASE_SUITE_ONLY(why) \
  GTEST_SKIP() << "runs in the Release suite only (too slow under AddressSanitizer): " << (why)
#else
#define ORTHOSIM_RELEASE_SUITE_ONLY(why) static_cast<void>(0)
#endif
