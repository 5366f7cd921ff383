// Two tiers of errors (STYLE.md #8): broken invariants are LOOPBOUND_CHECKs (abort with
// location); bad input is a value: an InputError that names the file and the element,
// carried by Expected<T> up to the CLI, which prints it and exits with code 2.
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <variant>

namespace loopbound {

/// What is wrong with an input, and where. `file` is the path as given by the user;
/// `element` names the place ("line 17", "face 42", "vertex 7", "accessor 3"); both may
/// be empty when unknown. what() renders "file: element: message".
struct InputError {
  std::string file;
  std::string element;
  std::string message;

  [[nodiscard]] std::string what() const {
    std::string s;
    if (!file.empty()) s += file + ": ";
    if (!element.empty()) s += element + ": ";
    return s + message;
  }
};

/// A number in a message, to six significant digits ("1e+200", "3e-09"): std::to_string's
/// fixed six decimals print a bound of 3e-9 as 0.000000.
inline std::string formatForMessage(double x) {
  char text[32];
  std::snprintf(text, sizeof text, "%.6g", x);
  return text;
}

/// Either a value or an InputError (a minimal std::expected, which C++20 lacks).
template <class T>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : state_(std::move(value)) {}              // NOLINT: implicit by design
  Expected(InputError error) : state_(std::move(error)) {}     // NOLINT: implicit by design

  [[nodiscard]] bool ok() const { return state_.index() == 0; }
  explicit operator bool() const { return ok(); }

  T& value() & { return std::get<0>(state_); }
  const T& value() const& { return std::get<0>(state_); }
  T&& value() && { return std::get<0>(std::move(state_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }

  [[nodiscard]] const InputError& error() const { return std::get<1>(state_); }

 private:
  std::variant<T, InputError> state_;
};

/// Success or an InputError, for operations without a result value.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(InputError error) : error_(std::move(error)), ok_(false) {}  // NOLINT
  static Status success() { return {}; }
  [[nodiscard]] bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  [[nodiscard]] const InputError& error() const { return error_; }

 private:
  InputError error_;
  bool ok_ = true;
};

[[noreturn]] inline void checkFailed(const char* expr, const char* file, int line) {
  std::fprintf(stderr, "loopbound: internal check failed: %s at %s:%d\n", expr, file, line);
  std::abort();
}

}  // namespace loopbound

/// Invariant check, active in every build type (the guarantee depends on invariants).
#define LOOPBOUND_CHECK(expr) \
  ((expr) ? static_cast<void>(0) : ::loopbound::checkFailed(#expr, __FILE__, __LINE__))
