#include "reports/output_files.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "layouts/errors.hpp"

namespace cavsim {

void check_writable_file_path(const std::string& path, const std::string& key) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(key + ": " + path + " is a directory, not a file name");
  fs::path ancestor = fs::absolute(fs::path(path), ec).parent_path();
  while (!ancestor.empty() && !fs::exists(ancestor, ec) && ancestor != ancestor.root_path()) ancestor = ancestor.parent_path();
  if (!fs::is_directory(ancestor, ec) || ::access(ancestor.c_str(), W_OK | X_OK) != 0)
    throw InputError(key + ": " + path + " cannot be written (" + ancestor.string() + " is not a writable directory)");
}

void check_writable_directory(const std::string& path, const std::string& key) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (path.empty()) throw InputError(key + ": an output directory is required");
  if (fs::exists(path, ec)) {
    if (!fs::is_directory(path, ec)) throw InputError(key + ": " + path + " exists and is not a directory");
    if (::access(path.c_str(), W_OK | X_OK) != 0) throw InputError(key + ": " + path + " is not a writable directory");
    return;
  }
  check_writable_file_path(path, key);  // missing: its nearest existing ancestor must be writable
}

void copy_file_atomically(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  if (!in) throw InputError(from + ": cannot read file");
  std::ostringstream text;
  text << in.rdbuf();
  write_file_atomically(to, text.str());
}

void require_finite(const nlohmann::json& value, const std::string& where) {
  if (value.is_number_float() && !std::isfinite(value.get<double>()))
    throw NumericalError("result " + (where.empty() ? std::string("value") : where) + " is not finite");
  if (value.is_object())
    for (const auto& [key, item] : value.items()) require_finite(item, where.empty() ? key : where + "." + key);
  if (value.is_array())
    for (size_t i = 0; i < value.size(); ++i) require_finite(value[i], where + "[" + std::to_string(i) + "]");
}

std::string json_text(const nlohmann::json& value) {
  require_finite(value);
  return value.dump(2) + "\n";
}

std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\r\n") == std::string::npos) return text;
  std::string out = "\"";
  for (char c : text) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string xml_escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    if (c == '<') out += "&lt;";
    else if (c == '>') out += "&gt;";
    else if (c == '&') out += "&amp;";
    else if (c == '"') out += "&quot;";
    else if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n' && c != '\r') out += "\xEF\xBF\xBD";  // U+FFFD: XML has no such characters
    else out += c;
  }
  return out;
}

}  // namespace cavsim
