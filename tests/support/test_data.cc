#include "tests/support/test_data.h"

#include <atomic>
#include <string>
#include <unistd.h>

#include "body/paths.h"

namespace embody::testing {

bool haveMakehuman() {
  return std::filesystem::exists(makehumanDir() / "public/data/targets/targets.bin");
}

const MakehumanData& makehuman() {
  static const MakehumanData loaded = MakehumanData::load(makehumanDir());
  return loaded;
}

std::filesystem::path sharedDataDir() {
  const std::filesystem::path dir = EMBODY_SHARED_DATA_DIR;
  return std::filesystem::exists(dir / "mocap") ? dir : std::filesystem::path();
}

std::filesystem::path scratchDir() {
  static std::atomic<int> counter{0};
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "x";
  const auto dir = std::filesystem::temp_directory_path() /
                   ("embody-test-" + std::to_string(::getpid()) + "-" + name + "-" +
                    std::to_string(counter++));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace embody::testing
