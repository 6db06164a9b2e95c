// Locating test data. MakeHuman data lives in the set-up cache (body/paths.h); the real
// data of ../shared/data is only in a developer's or CI's checkout. Tests needing either
// skip with a message saying what is missing. The MakeHuman part links body
// (embody_test_makehuman); tests below body need only tests/support/data_dirs.h.
#pragma once

#include <gtest/gtest.h>

#include "body/makehuman.h"
#include "tests/support/data_dirs.h"

namespace embody::testing {

// The MakeHuman package from the cache, loaded once per test program (about a second).
// Call only after EMBODY_REQUIRE_MAKEHUMAN().
const MakehumanData& makehuman();

// True when the MakeHuman package is unpacked in the cache.
bool haveMakehuman();

}  // namespace embody::testing

#define EMBODY_REQUIRE_MAKEHUMAN()                                                     \
  do {                                                                                 \
    if (!::embody::testing::haveMakehuman())                                           \
      GTEST_SKIP() << "MakeHuman data not in the cache: run scripts/setup.sh (or set " \
                      "EMBODY_CACHE)";                                                 \
  } while (0)
