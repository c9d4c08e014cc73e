#pragma once
// Writing result files: atomically (temporary file + rename), never with a NaN inside.
#include <nlohmann/json.hpp>
#include <string>

#include "layouts/files.hpp"  // write_file_atomically

namespace cavsim {

// Checks, before any work, that write_file_atomically(path, ...) can succeed: path is not a
// directory and its nearest existing ancestor is a writable directory. Writes nothing;
// InputError naming `key` and the path otherwise.
void check_writable_file_path(const std::string& path, const std::string& key);

// The same check for a directory that files will be written into (created when missing): an
// existing path must be a writable directory, a missing one must have a writable ancestor.
void check_writable_directory(const std::string& path, const std::string& key);

// Throws NumericalError naming the first key whose number is NaN or infinite.
void require_finite(const nlohmann::json& value, const std::string& where = "");

// Pretty JSON text (2-space indent, trailing newline) after require_finite.
std::string json_text(const nlohmann::json& value);

// Text with <, >, & and " replaced by entities, and control characters XML does not allow
// by U+FFFD, for SVG and HTML.
std::string xml_escape(const std::string& text);

// One CSV field: as it is, or in double quotes (inner quotes doubled, RFC 4180) when it
// holds a comma, a quote or a line break.
std::string csv_field(const std::string& text);

// Copies a file atomically (same guarantees as write_file_atomically).
void copy_file_atomically(const std::string& from, const std::string& to);

}  // namespace cavsim
