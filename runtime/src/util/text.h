// Small text helpers shared by the modules (util is below every one of them).
#pragma once

#include <cctype>
#include <string>

namespace mopt::util {

// ASCII lower case (file extensions, class and format names).
inline std::string lower_ascii(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace mopt::util
