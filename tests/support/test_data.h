// Locating test data. MakeHuman data lives in the set-up cache (body/paths.h); the real
// data of ../shared/data is only in a developer's or CI's checkout. Tests needing either
// skip with a message saying what is missing.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>

#include "body/makehuman.h"

namespace embody::testing {

// The MakeHuman package from the cache, loaded once per test program (about a second).
// Call only after EMBODY_REQUIRE_MAKEHUMAN().
const MakehumanData& makehuman();

// True when the MakeHuman package is unpacked in the cache.
bool haveMakehuman();
// ../shared/data beside the project, or an empty path when it is absent.
std::filesystem::path sharedDataDir();
// A fresh empty directory under the system temp dir, unique per test.
std::filesystem::path scratchDir();

}  // namespace embody::testing

#define EMBODY_REQUIRE_MAKEHUMAN()                                                        \
  do {                                                                                    \
    if (!::embody::testing::haveMakehuman())                                              \
      GTEST_SKIP() << "MakeHuman data not in the cache: run scripts/setup.sh (or set "    \
                      "EMBODY_CACHE)";                                                    \
  } while (0)

#define EMBODY_REQUIRE_SHARED_DATA()                                                      \
  do {                                                                                    \
    if (::embody::testing::sharedDataDir().empty())                                       \
      GTEST_SKIP() << "../shared/data is absent (only developers' and CI's checkouts "    \
                      "have it)";                                                         \
  } while (0)

// Accuracy figures on large data are the release build's job: under AddressSanitizer the
// same code paths run in the smaller tests, and CI's time goes to those.
#if defined(__SANITIZE_ADDRESS__)
#define EMBODY_SKIP_UNDER_SANITIZER()                                                     \
  GTEST_SKIP() << "accuracy figures on the full default model: release build only (the " \
                  "sanitizer build runs the same code in the smaller tests)"
#else
#define EMBODY_SKIP_UNDER_SANITIZER() \
  do {                                \
  } while (0)
#endif
