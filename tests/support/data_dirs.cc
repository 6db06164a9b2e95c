#include "tests/support/data_dirs.h"

#include <unistd.h>

#include <atomic>
#include <string>

namespace embody::testing {

std::filesystem::path sharedDataDir() {
  const std::filesystem::path dir = EMBODY_SHARED_DATA_DIR;
  return std::filesystem::exists(dir / "mocap") ? dir : std::filesystem::path();
}

std::filesystem::path scratchDir() {
  static std::atomic<int> counter{0};
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "x";
  const auto dir =
      std::filesystem::temp_directory_path() /
      ("embody-test-" + std::to_string(::getpid()) + "-" + name + "-" + std::to_string(counter++));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace embody::testing
