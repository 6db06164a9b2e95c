// Test data directories that need no layer above core: ../shared/data (only in a
// developer's or CI's checkout) and per-test scratch directories. Tests needing shared
// data skip with a message saying what is missing. The MakeHuman part is
// tests/support/test_data.h (it links body).
#pragma once

#include <gtest/gtest.h>

#include <filesystem>

namespace embody::testing {

// ../shared/data beside the project, or an empty path when it is absent.
std::filesystem::path sharedDataDir();
// A fresh empty directory under the system temp dir, unique per test.
std::filesystem::path scratchDir();

}  // namespace embody::testing

#define EMBODY_REQUIRE_SHARED_DATA()                                                   \
  do {                                                                                 \
    if (::embody::testing::sharedDataDir().empty())                                    \
      GTEST_SKIP() << "../shared/data is absent (only developers' and CI's checkouts " \
                      "have it)";                                                      \
  } while (0)

// Accuracy figures on large data are the release build's job: under AddressSanitizer the
// same code paths run in the smaller tests, and CI's time goes to those.
#if defined(__SANITIZE_ADDRESS__)
#define EMBODY_SKIP_UNDER_SANITIZER()                                                    \
  GTEST_SKIP() << "accuracy figures on the full default model: release build only (the " \
                  "sanitizer build runs the same code in the smaller tests)"
#else
#define EMBODY_SKIP_UNDER_SANITIZER() \
  do {                                \
  } while (0)
#endif
