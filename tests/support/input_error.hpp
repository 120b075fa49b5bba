#pragma once
// Hostile-input tests (issue 10): the message of the InputError an action throws, and the check
// that it is one line, starts with the expected prefix (the file) and names the defect.
#include <gtest/gtest.h>

#include <string>

#include "orthosim/core/error.hpp"

namespace orthosim::test {

/// The message of the InputError that `action()` throws ("" when it throws none).
template <typename F>
std::string input_error_of(F&& action) {
  try {
    action();
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

inline void expect_input_error(const std::string& message, const std::string& prefix, const std::string& defect) {
  ASSERT_FALSE(message.empty()) << "no InputError; expected one about " << defect;
  EXPECT_EQ(message.rfind(prefix, 0), 0u) << message;
  EXPECT_NE(message.find(defect), std::string::npos) << message;
  EXPECT_EQ(message.find('\n'), std::string::npos) << "not one line: " << message;
}

}  // namespace orthosim::test
