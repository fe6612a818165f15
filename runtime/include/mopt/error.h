// The one exception type of mopt. Its message names the file, node or tensor and what is wrong.
#pragma once

#include <stdexcept>
#include <string>

namespace mopt {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

}  // namespace mopt
