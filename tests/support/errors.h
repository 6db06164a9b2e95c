// Checking embody::Error messages in tests: EXPECT_ERROR_HAS(call, text) expects `call` to
// throw embody::Error with `text` in its message.
#pragma once

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "core/error.h"

namespace embody::testing {

// The message of the embody::Error `call` throws, or "(no exception)".
inline std::string errorOf(const std::function<void()>& call) {
  try {
    call();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no exception)";
}

}  // namespace embody::testing

#define EXPECT_ERROR_HAS(call, text)                                        \
  do {                                                                      \
    const std::string message_ = ::embody::testing::errorOf([&] { call; }); \
    EXPECT_NE(message_.find(text), std::string::npos) << message_;          \
  } while (0)
