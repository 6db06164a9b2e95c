#include "tests/support/test_data.h"

#include "body/paths.h"

namespace embody::testing {

bool haveMakehuman() {
  return std::filesystem::exists(makehumanDir() / "public/data/targets/targets.bin");
}

const MakehumanData& makehuman() {
  static const MakehumanData loaded = MakehumanData::load(makehumanDir());
  return loaded;
}

}  // namespace embody::testing
