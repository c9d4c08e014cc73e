#pragma once
// Message helpers shared by the layouts sources. Every InputError they build is one line,
// "<source>: <key>: <reason>".
#include <cmath>
#include <sstream>
#include <string>

#include "layouts/errors.hpp"
#include "layouts/layout.hpp"

namespace cavsim {

// A number as people write it: up to 6 significant digits, no trailing zeros ("0.4", "15").
inline std::string format_number(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

// The one-line error "<source>: <key>: <reason>".
inline InputError input_error(const std::string& source, const std::string& key, const std::string& reason) {
  return InputError(source + ": " + key + ": " + reason);
}

// What messages call a layout: its file, or its name when it was built in code.
inline std::string message_source(const Layout& layout) {
  return layout.source.empty() ? "layout '" + layout.name + "'" : layout.source;
}

// Throws unless value is finite and > 0.
inline void require_positive(const std::string& source, const std::string& key, double value) {
  if (!(value > 0) || !std::isfinite(value))
    throw input_error(source, key, "must be positive, got " + format_number(value));
}

// Throws unless value is finite and >= 0.
inline void require_non_negative(const std::string& source, const std::string& key, double value) {
  if (!(value >= 0) || !std::isfinite(value))
    throw input_error(source, key, "must be >= 0, got " + format_number(value));
}

}  // namespace cavsim
