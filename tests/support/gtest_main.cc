// The test programs' main: GoogleTest's, except that a run in which every test skipped
// (no MakeHuman data, no ../shared/data, a sanitizer build) exits with kSkipped, which
// ctest reports as skipped (SKIP_RETURN_CODE, cmake/embody.cmake) instead of passed. A
// failure still fails; a run with some tests passed and some skipped passes.
#include <gtest/gtest.h>

namespace {

constexpr int kSkipped = 77;

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  const int result = RUN_ALL_TESTS();
  const ::testing::UnitTest& unit = *::testing::UnitTest::GetInstance();
  if (result == 0 && unit.successful_test_count() == 0 && unit.skipped_test_count() > 0) {
    return kSkipped;
  }
  return result;
}
