#include "layouts/files.hpp"

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "layouts/errors.hpp"

namespace cavsim {

namespace {
namespace fs = std::filesystem;

// Writes text to tmp; false with errno's reason in `why` when that fails.
bool write_plain(const std::string& tmp, const std::string& text, std::string& why) {
  errno = 0;
  std::ofstream out(tmp, std::ios::binary);
  out << text;
  out.close();  // a write error may show only when the buffer is flushed
  if (out) return true;
  why = errno ? std::strerror(errno) : "write failed";
  return false;
}
}  // namespace

std::string read_file_text(const std::string& path) {
  std::error_code ec;
  if (fs::exists(path, ec) && !fs::is_regular_file(path, ec)) throw InputError(path + ": not a file");
  std::ifstream file(path, std::ios::binary);
  if (!file) throw InputError(path + ": cannot open file (" + std::strerror(errno) + ")");
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

void write_file_atomically(const std::string& path, const std::string& text) {
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) fs::create_directories(target.parent_path(), ec);
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  std::string why;
  if (!write_plain(tmp, text, why)) {
    fs::remove(tmp, ec);
    throw InputError(path + ": cannot write file (" + why + ")");
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw InputError(path + ": cannot write file (" + ec.message() + ")");
  }
}

void write_files_atomically(const std::string& dir, const std::vector<std::pair<std::string, std::string>>& files) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw InputError(dir + ": cannot create directory (" + ec.message() + ")");
  // Named by host and process: shards on several machines may write into one shared folder.
  char host[256] = "host";
  ::gethostname(host, sizeof host - 1);
  const fs::path staging = fs::path(dir) / (".cavsim-staging-" + std::string(host) + "-" + std::to_string(::getpid()));
  fs::remove_all(staging, ec);
  fs::create_directories(staging, ec);
  const auto fail = [&](const std::string& name, const std::string& why) {
    fs::remove_all(staging, ec);
    throw InputError((fs::path(dir) / name).string() + ": cannot write file (" + why + ")");
  };
  if (ec) fail(staging.filename().string(), ec.message());
  for (std::size_t k = 0; k < files.size(); ++k) {
    const std::string& name = files[k].first;
    if (fs::is_directory(fs::path(dir) / name, ec)) fail(name, "a directory of that name is in the way");
    std::string why;
    if (!write_plain((staging / ("new-" + std::to_string(k))).string(), files[k].second, why)) fail(name, why);
  }
  // Each file replaces its predecessor by a rename; the predecessors wait in the staging
  // folder, so that a rename that fails puts every file back as it was.
  std::vector<bool> had_old(files.size(), false);
  for (std::size_t k = 0; k < files.size(); ++k) {
    const fs::path target = fs::path(dir) / files[k].first;
    fs::create_directories(target.parent_path(), ec);
    had_old[k] = fs::exists(target, ec);
    std::error_code moved;
    if (had_old[k]) fs::rename(target, staging / ("old-" + std::to_string(k)), moved);
    if (!moved) fs::rename(staging / ("new-" + std::to_string(k)), target, moved);
    if (moved) {
      for (std::size_t back = k + 1; back-- > 0;) {
        const fs::path placed = fs::path(dir) / files[back].first;
        if (back < k) fs::remove(placed, ec);
        if (had_old[back]) fs::rename(staging / ("old-" + std::to_string(back)), placed, ec);
      }
      fail(files[k].first, moved.message());
    }
  }
  fs::remove_all(staging, ec);
}

}  // namespace cavsim
