#pragma once
/// @file expected.h
/// Small error-or-value types shared by the core library.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>
#include <variant>

namespace propeml {

/// Thrown by every `Params::validate()`. The message always names the
/// parameter key and the offending value, e.g.
/// `map.resolution_m = 0.05: must be in [0.2, 1.5]`.
class ParamError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Builds the ParamError message `<key> = <value>: <requirement>`.
template <typename T>
ParamError paramError(const std::string& key, const T& value, const std::string& requirement) {
  std::ostringstream os;
  os << key << " = " << value << ": " << requirement;
  return ParamError(os.str());
}

/// Either a value or a human-readable error message (no exceptions on the
/// query path: a bad request is an expected event, not a bug).
template <typename T>
class Expected {
 public:
  Expected(T value) : v_(std::move(value)) {}  // NOLINT: implicit on purpose
  static Expected failure(std::string message) { return Expected(Error{std::move(message)}); }

  bool ok() const { return std::holds_alternative<T>(v_); }
  explicit operator bool() const { return ok(); }

  /// The value; throws std::logic_error if this holds an error.
  const T& value() const {
    if (!ok()) throw std::logic_error("Expected::value() on an error: " + error());
    return std::get<T>(v_);
  }
  T& value() {
    if (!ok()) throw std::logic_error("Expected::value() on an error: " + error());
    return std::get<T>(v_);
  }
  const T& operator*() const { return value(); }
  const T* operator->() const { return &value(); }

  /// The error message; empty when this holds a value.
  std::string error() const { return ok() ? std::string() : std::get<Error>(v_).message; }

 private:
  struct Error {
    std::string message;
  };
  explicit Expected(Error e) : v_(std::move(e)) {}
  std::variant<T, Error> v_;
};

}  // namespace propeml
