#pragma once
/// @file propeml/common/expected.h
/// Small error-or-value types shared by the core library.
///
/// Error handling in the core (one style):
/// - Every failure a caller must handle at run time (a file that cannot be
///   read or written, bad input data, a query the map cannot answer) is
///   returned as an `Expected<T>`, or `Expected<void>` when there is no
///   value. Both are [[nodiscard]]: dropping one is a compiler warning (an
///   error with -DPROPEML_WERROR=ON). The message is for people: it names
///   the file, line, key or value at fault.
/// - Exceptions only where no value can be returned: `ParamError` from
///   every `Params::validate()` and from constructors given invalid Params (a
///   programming or configuration error; the ROS loader turns it into a
///   refusal naming the key), and `std::logic_error` from
///   `Expected::value()` on an error (a caller that did not check).
/// - A `bool` answers a yes/no question (`addressable()`, `trained()`), never
///   "it failed"; a lookup that may find nothing returns `std::optional`.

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

namespace detail {
/// A failure's message is never empty (so `error().empty()` means success).
inline std::string failureMessage(std::string message) {
  return message.empty() ? std::string("error (no message given)") : message;
}
}  // namespace detail

/// Either a value or a human-readable error message (no exceptions on the
/// query path: a bad request is an expected event, not a bug).
template <typename T>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : v_(std::move(value)) {}  // NOLINT: implicit on purpose
  /// An error; an empty message is replaced by a placeholder.
  static Expected failure(std::string message) { return Expected(Error{detail::failureMessage(std::move(message))}); }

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

/// Success or a human-readable error message, for an operation that has no
/// value to return (writing a file, adding a sample). A default-constructed
/// Expected<void> is a success:
///
///     Expected<void> save(const std::string& path) {
///       if (!out) return Expected<void>::failure(path + ": cannot write");
///       return Expected<void>::success();
///     }
///     if (const Expected<void> st = save(path); !st) log(st.error());
template <>
class [[nodiscard]] Expected<void> {
 public:
  /// Success.
  Expected() = default;
  static Expected success() { return Expected(); }
  /// An error; an empty message is replaced by a placeholder.
  static Expected failure(std::string message) {
    Expected e;
    e.failed_ = true;
    e.message_ = detail::failureMessage(std::move(message));
    return e;
  }

  bool ok() const { return !failed_; }
  explicit operator bool() const { return ok(); }

  /// Nothing; throws std::logic_error if this holds an error (for callers
  /// where a failure is a bug, as Expected<T>::value()).
  void value() const {
    if (failed_) throw std::logic_error("Expected::value() on an error: " + message_);
  }

  /// The error message; empty on success (a copy, as Expected<T>::error(),
  /// so `const std::string& e = f().error();` cannot dangle).
  std::string error() const { return message_; }

 private:
  bool failed_ = false;
  std::string message_;
};

/// `p.validate()` as an Expected<void>: its ParamError's message (which names
/// the key and the value) as the error. For the functions that return an
/// Expected and take Params (one conversion here, not a try/catch in each).
template <class P>
Expected<void> validateParams(const P& p) {
  try {
    p.validate();
  } catch (const ParamError& e) {
    return Expected<void>::failure(e.what());
  }
  return Expected<void>::success();
}

}  // namespace propeml
