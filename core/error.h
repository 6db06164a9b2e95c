// The one exception type of embody: thrown for bad input (a missing or corrupt file, an
// unknown name, a wrong size) with a message naming the file, field or frame. Ordinary
// failure of an algorithm (no solution) is a return value, not an exception.
#pragma once

#include <stdexcept>
#include <string>

namespace embody {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace embody
