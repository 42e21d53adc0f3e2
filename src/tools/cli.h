// Command-line parsing shared by propeml's tools: CLI11 (Debian libcli11-dev)
// with one error convention. --help prints CLI11's help and exits 0; a bad
// command line prints "<tool>: <what is wrong>" and "(see <tool> --help)" on
// stderr and exits 2; a tool exits 1 for a run that fails (files, data),
// through fail(). The tools' JSON: jsonText(); their numbers in text: fmt().
#pragma once

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "propeml/io/io.h"

namespace propeml {
namespace cli {

/// The tool's name in fail()'s message (configure() sets it from the app).
inline std::string& toolName() {
  static std::string name = "propeml";
  return name;
}

/// A CLI11 application with propeml's help layout: the default value of
/// every option shown, options described in a wide column.
inline void configure(CLI::App& app) {
  app.option_defaults()->always_capture_default();
  app.get_formatter()->column_width(34);
  toolName() = app.get_name();
}

/// Reports a failed run: "<tool>: <msg>" on stderr, exit status 1.
[[noreturn]] inline void fail(const std::string& msg) {
  std::cerr << toolName() << ": " << msg << "\n";
  std::exit(1);
}

/// `v` with `decimals` digits after the point (formatFixed), for the tools'
/// messages and text files.
inline std::string fmt(double v, int decimals) { return formatFixed(v, decimals); }

/// A tool's JSON document (nlohmann-json, keys in the order they were set).
using Json = nlohmann::ordered_json;

/// The text of a tool's JSON file: one value per line, a newline at the end.
/// Strings are escaped as JSON wants (quotes, backslashes, every control
/// character); a non-finite number (NaN, +-inf) is written as null (what
/// nlohmann-json's serializer does with a double that is not finite); bytes
/// that are not UTF-8 (e.g. in a path) become U+FFFD instead of an exception.
inline std::string jsonText(const Json& j) {
  return j.dump(1, ' ', false, Json::error_handler_t::replace) + "\n";
}

/// Reports a bad command line (exit status 2).
[[noreturn]] inline void usageError(const CLI::App& app, const std::string& msg) {
  std::cerr << app.get_name() << ": " << msg << "\n(see " << app.get_name() << " --help)\n";
  std::exit(2);
}

/// Parses argv: --help prints the help and exits 0, a parse error exits 2
/// through usageError().
inline void parseOrExit(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    std::exit(app.exit(e));
  } catch (const CLI::CallForAllHelp& e) {
    std::exit(app.exit(e));
  } catch (const CLI::ParseError& e) {
    usageError(app, e.what());
  }
}

/// Validator: a finite number (CLI11 reads "nan" and "inf" as numbers).
inline const CLI::Validator& finite() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        char* end = nullptr;
        const double d = std::strtod(s.c_str(), &end);
        if (s.empty() || *end != '\0' || !std::isfinite(d)) return "'" + s + "' is not a finite number";
        return std::string();
      },
      "");  // no tag in --help
  return v;
}

/// Validator: a whole number >= 0 (CLI11 reads "-1" into an unsigned as 2^64 - 1).
inline const CLI::Validator& nonNegativeInteger() {
  static const CLI::Validator v(
      [](std::string& s) -> std::string {
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) {
          return "'" + s + "' is not a non-negative integer";
        }
        return std::string();
      },
      "");
  return v;
}

/// "1,2.5,-3" -> {1, 2.5, -3}; an error (naming `what`) unless exactly n
/// finite numbers.
inline std::vector<double> numberList(const CLI::App& app, const std::string& s, std::size_t n,
                                      const std::string& what) {
  std::vector<double> v;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(x)) usageError(app, what + ": '" + item + "' is not a number");
    v.push_back(x);
  }
  if (v.size() != n) {
    usageError(app, what + ": expected " + std::to_string(n) + " comma-separated numbers, got '" + s + "'");
  }
  return v;
}

}  // namespace cli
}  // namespace propeml
